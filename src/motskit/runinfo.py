"""Record what produced an output: command, config, seed, versions, time."""

from __future__ import annotations

import json
import platform
import sys
import time
from pathlib import Path


def versions() -> dict:
    """Installed versions, read from package metadata (importing torch just to ask costs seconds)."""
    from importlib import metadata

    import motskit

    out = {"motskit": motskit.__version__, "python": platform.python_version()}
    for dist in ("numpy", "torch", "torchvision", "scipy", "pycocotools", "opencv-python-headless",
                 "onnxruntime", "trackeval"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            pass
    if "torch" in sys.modules:
        import torch

        out["cuda"] = torch.version.cuda if torch.cuda.is_available() else None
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
    from motskit.fileio import atomic_write_text

    return atomic_write_text(out_dir / name, json.dumps(rec, indent=2, default=str))
