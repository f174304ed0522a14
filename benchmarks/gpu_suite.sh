#!/usr/bin/env bash
# The GPU check of issue 17 on a lent machine (device tool), from the repository root:
#   device run: command "bash benchmarks/gpu_suite.sh", carry [".whl"], timeout_s 560
# Installs the carried wheels (scripts/prepare_wheels.sh made them) into /tmp/site, then runs
# benchmarks/gpu_suite.py against the machine's own torch with PYTHONPATH=src. Arguments are
# passed on (e.g. --parts tests,latency_solov2 or --budget-s 300). Output: $OUT/gpu_suite.json,
# $OUT/gpu_suite.log, a summary on stdout.
set -uo pipefail
cd "$(dirname "$0")/.."
export PYTHONUNBUFFERED=1
SITE=/tmp/site
if ls .whl/*.whl >/dev/null 2>&1; then
    python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade --target "$SITE" .whl/*.whl \
        || { echo "wheel install failed"; exit 2; }
    export PYTHONPATH="src:$SITE${PYTHONPATH:+:$PYTHONPATH}"
else
    echo "no .whl/*.whl (run scripts/prepare_wheels.sh here and carry .whl): pycocotools may be missing"
    export PYTHONPATH="src${PYTHONPATH:+:$PYTHONPATH}"
fi
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader 2>/dev/null || true
exec python3 benchmarks/gpu_suite.py --out "${OUT:-benchmarks/results}" "$@"
