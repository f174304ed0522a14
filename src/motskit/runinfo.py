"""Record what produced an output: command, config, seed, versions, time."""

from __future__ import annotations

import json
import platform
import sys
import time
from pathlib import Path


def versions() -> dict:
    import numpy

    import motskit

    out = {"motskit": motskit.__version__, "python": platform.python_version(), "numpy": numpy.__version__}
    for mod in ("torch", "torchvision", "scipy", "pycocotools", "cv2"):
        try:
            m = __import__(mod)
            out[mod] = getattr(m, "__version__", "?")
        except ImportError:
            pass
    return out


def write_run_record(out_dir, config: dict | None = None, seed: int | None = None, extra: dict | None = None,
                     name: str = "run.json") -> Path:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    rec = {
        "command": sys.argv,
        "time": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "seed": seed,
        "config": config or {},
        "versions": versions(),
        "platform": platform.platform(),
    }
    if extra:
        rec.update(extra)
    p = out_dir / name
    p.write_text(json.dumps(rec, indent=2, default=str))
    return p
