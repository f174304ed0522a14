"""Run the README's demo (`motskit demo`) and store what it printed: KITTI MOTS metrics per
class and per-stage latency, with the run record, in benchmarks/results/demo.json.

    python benchmarks/demo.py [--frames 40]

The demo is the main job on its built-in default (a held-out synthetic sequence, the bundled
weights, the default tracker), so this row is what a fresh clone's `make demo` shows on this
machine. Its latency depends on the machine's load, which the record holds.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _harness as H  # noqa: E402

METRICS = ("sMOTSA", "MOTSA", "MOTSP", "Recall", "Precision", "IDS", "HOTA", "AssA", "DetA")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=40, help="passed to motskit demo (its default is 40)")
    ap.add_argument("--out", default="demo", help="result name under benchmarks/results/")
    args = ap.parse_args(argv)
    run = H.record(args)
    motskit = str(Path(sys.executable).with_name("motskit"))
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "demo_out"
        cmd = [motskit, "demo", "--out", str(out), "--frames", str(args.frames), "--quiet"]
        t = H.measure(lambda: subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL), repeats=1, warmup=0)
        report = json.loads((out / "eval.json").read_text())
        timings = json.loads((out / "results" / "timings.json").read_text())
        tracked = json.loads((out / "results" / "run.json").read_text())
    # fractions in eval.json, percentages as printed; IDS is a count
    pct = lambda k, v: v if k == "IDS" else 100.0 * v  # noqa: E731
    rows = [{"class": cls, **{k: pct(k, report["combined"][cls][k]) for k in METRICS}} for cls in report["classes"]]
    rows.append({"class": "mean", **{k: pct(k, report["mean"][k]) for k in METRICS if k in report["mean"]}})
    stages = {k: v["mean_ms"] for k, v in timings.items()}
    p = H.write_result(args.out, rows, run, extra={
        "stages_mean_ms": stages, "overall_mean_ms": sum(stages.values()),
        "demo_wall_s": t.stat("run", "min", unit="s"), "demo_command": cmd[1:],
        "demo_config": tracked.get("config"), "frames": tracked.get("frames")})
    print(H.table(["class", *METRICS], [[r["class"], *[r.get(k) for k in METRICS]] for r in rows]))
    print(H.table(["stage", "mean ms"], list(stages.items())))
    print(f"wrote {p}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
