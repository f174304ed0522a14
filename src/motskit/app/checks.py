"""Checks made before any model is loaded or frame processed, with errors that say what
to change: output paths usable and writable, the device available, option values in range."""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path


def check_output_dir(path, option: str = "--out") -> Path:
    """The folder exists (or is created) and a file can be written in it."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise ValueError(f"{option} {p}: exists and is not a folder (give a folder for the outputs)")
    try:
        p.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=".motskit-write-check-", dir=p)
        os.close(fd)
        os.unlink(tmp)
    except OSError as e:
        raise ValueError(f"{option} {p}: cannot write there ({e.strerror or e})") from None
    return p


def check_output_file(path, option: str) -> Path:
    """`path` can be written as a file: not a folder, its folder writable."""
    p = Path(path)
    if p.is_dir():
        raise ValueError(f"{option} {p}: is a folder; give a file name (e.g. {p / 'metrics.json'})")
    check_output_dir(p.parent if str(p.parent) else Path("."), option=f"{option} {p}: folder")
    if p.exists() and not os.access(p, os.W_OK):
        raise ValueError(f"{option} {p}: file is not writable")
    return p


def check_device(device: str, option: str = "--device") -> str:
    """A torch device string that exists on this machine (cpu, cuda, cuda:N, mps)."""
    import torch

    s = str(device)
    try:
        dev = torch.device(s)
    except (RuntimeError, ValueError):
        raise ValueError(f"{option} {s!r}: not a device; use cpu, cuda, cuda:N or mps") from None
    if dev.type == "cuda":
        if not torch.cuda.is_available():
            raise ValueError(f"{option} {s}: CUDA is not available on this machine (no GPU, or torch "
                             "built without CUDA); use --device cpu")
        n = torch.cuda.device_count()
        if dev.index is not None and dev.index >= n:
            raise ValueError(f"{option} {s}: this machine has {n} CUDA device(s) (cuda:0..cuda:{n - 1})")
    elif dev.type == "mps":
        if not (getattr(torch.backends, "mps", None) and torch.backends.mps.is_available()):
            raise ValueError(f"{option} {s}: MPS is not available on this machine")
    elif dev.type != "cpu":
        raise ValueError(f"{option} {s!r}: device type {dev.type} is not supported; use cpu, cuda or mps")
    return s


def check_max_frames(n, option: str = "--max-frames"):
    if n is None:
        return None
    if isinstance(n, bool) or int(n) != n or n < 1:
        raise ValueError(f"{option} {n}: must be a whole number >= 1 (leave it out for all frames)")
    return int(n)


def check_range(value, lo, hi, option: str):
    if value is None:
        return value
    v = float(value)
    if not math.isfinite(v) or (lo is not None and v < lo) or (hi is not None and v > hi):
        rng = f"[{lo if lo is not None else '-inf'}, {hi if hi is not None else 'inf'}]"
        raise ValueError(f"{option} {value}: must be in {rng}")
    return value
