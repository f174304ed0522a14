"""Shared benchmark harness: one timer, one table printer, one result writer.

Every benchmark under benchmarks/ uses it so that each published number comes with the
same run record (command, git commit, versions, seed, load average, CPU model) and the same
statistics (minimum and median of wall and CPU time over interleaved runs).

    import _harness as H          # scripts run as `python benchmarks/NAME.py` have benchmarks/ on sys.path

    run = H.record(args, seed=args.seed)                    # at the start: command, commit, versions, ...
    t = H.interleaved({"motskit": f, "reference": g}, repeats=7, warmup=1, device="cpu")
    t.summary()            # {"motskit": {"wall_ms": {"min", "median", "mean", "n"}, "cpu_ms": {...}}, ...}
    t.ratio("reference", "motskit", stat="min")   # wall time of reference / motskit
    print(H.table(["what", "ms"], [["a", 1.0]]))   # markdown table
    H.write_result("NAME", rows, run, extra={...})   # benchmarks/results/NAME.json: {"run": ..., "rows": ...}

Interleaving: each repeat runs every callable once, and the order rotates from one repeat to
the next (A B C, B C A, C A B, ...), so a load that changes during the run (other processes
on a shared CPU) hits all of them alike. Warm-up calls are not timed. With a CUDA device the
timer synchronises before and after every call. CPU time is the process's (all threads), from
`time.process_time`, so a multi-threaded call can show more CPU than wall time.

The result file is the contract `benchmarks/report.py` reads: a JSON object with "run" (the
record, plus the load average at the end and the wall time of the whole run) and "rows" (a
list of flat-ish dicts, one per measured case), plus any extra top-level keys.
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Mapping, Sequence

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "benchmarks" / "results"

__all__ = ["REPO", "RESULTS", "Timings", "cpu_model", "git_commit", "interleaved", "load_average", "machine",
           "measure", "record", "stats", "table", "time_call", "write_result"]


# ---------------------------------------------------------------------------------------------
# machine and run record

def cpu_model() -> str:
    """The CPU's model name (from /proc/cpuinfo on Linux), else platform.processor()."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def load_average() -> list[float]:
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:  # not available on this platform
        return []


def machine() -> dict:
    """CPU model, logical CPUs, load average now, and the CUDA device when torch sees one."""
    out = {"cpu_model": cpu_model(), "cpus": os.cpu_count(), "load_average": load_average(),
           "platform": platform.platform()}
    torch = sys.modules.get("torch")
    if torch is not None:
        out["torch_threads"] = torch.get_num_threads()
        if torch.cuda.is_available():
            out["cuda_device"] = torch.cuda.get_device_name(0)
    return out


def git_commit(repo: Path = REPO) -> dict:
    """HEAD's hash and the tracked files that differ from it (the run may include uncommitted edits)."""
    def git(*a):
        return subprocess.run(["git", "-C", str(repo), *a], capture_output=True, text=True, timeout=20).stdout

    try:
        head = git("rev-parse", "HEAD").strip() or None
        dirty = [ln[3:] for ln in git("status", "--porcelain", "--untracked-files=no").splitlines() if ln.strip()]
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "modified": []}
    return {"commit": head, "modified": dirty}


def _versions() -> dict:
    try:
        from motskit.runinfo import versions

        return versions()
    except Exception:  # the harness must also work where motskit is not importable
        return {"python": platform.python_version()}


def record(args=None, seed: int | None = None, **extra) -> dict:
    """The run record: command, time (UTC), git commit, versions, seed, config (argparse
    namespace or dict), machine (CPU model, CPUs, load average at the start)."""
    cfg = vars(args) if args is not None and not isinstance(args, Mapping) else dict(args or {})
    rec = {
        "command": [Path(sys.executable).name, *sys.argv],
        "time_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "git": git_commit(),
        "versions": _versions(),
        "seed": seed,
        "config": {k: (v if isinstance(v, (int, float, str, bool, type(None), list)) else str(v)) for k, v in cfg.items()},
        "machine": machine(),
        "_t0": time.perf_counter(),
    }
    rec.update(extra)
    return rec


# ---------------------------------------------------------------------------------------------
# timing

def stats(values: Sequence[float]) -> dict:
    v = list(values)
    if not v:
        return {"min": None, "median": None, "mean": None, "n": 0}
    return {"min": min(v), "median": statistics.median(v), "mean": statistics.fmean(v), "n": len(v)}


def _sync_for(device) -> Callable[[], None] | None:
    if device is None:
        return None
    dev = str(getattr(device, "type", device))
    if not dev.startswith("cuda"):
        return None
    import torch

    return torch.cuda.synchronize


def time_call(fn: Callable[[], object], sync: Callable[[], None] | None = None) -> tuple[float, float]:
    """(wall, cpu) seconds of one call; synchronises before and after when given `sync`."""
    if sync:
        sync()
    w0, c0 = time.perf_counter(), time.process_time()
    fn()
    if sync:
        sync()
    return time.perf_counter() - w0, time.process_time() - c0


_SCALE = {"ms": 1e3, "s": 1.0}


@dataclass
class Timings:
    """Wall and CPU seconds per name, in the order they ran, and the load around the run."""

    wall: dict[str, list[float]] = field(default_factory=dict)
    cpu: dict[str, list[float]] = field(default_factory=dict)
    load_before: list[float] = field(default_factory=list)
    load_after: list[float] = field(default_factory=list)

    def summary(self, unit: str = "ms") -> dict:
        """Per name: {"wall_ms": stats, "cpu_ms": stats} (unit "ms" or "s": the keys read wall_s / cpu_s)."""
        scale = _SCALE[unit]
        return {k: {f"wall_{unit}": stats([x * scale for x in self.wall[k]]),
                    f"cpu_{unit}": stats([x * scale for x in self.cpu[k]])} for k in self.wall}

    def stat(self, name: str, stat: str = "min", kind: str = "wall", unit: str = "ms") -> float:
        """One statistic ("min", "median", "mean") of one name's wall or CPU time."""
        return stats([x * _SCALE[unit] for x in getattr(self, kind)[name]])[stat]

    def ratio(self, num: str, den: str, stat: str = "min", kind: str = "wall") -> float:
        """stat(num) / stat(den), e.g. ratio("reference", "motskit") = speed-up of motskit."""
        return self.stat(num, stat, kind) / self.stat(den, stat, kind)

    def as_dict(self, unit: str = "ms") -> dict:
        return {"summary": self.summary(unit), "load_before": self.load_before, "load_after": self.load_after}


def interleaved(fns: Mapping[str, Callable[[], object]], repeats: int, warmup: int = 1, device=None,
                rotate: bool = True) -> Timings:
    """Time several callables in interleaved rounds (see the module docstring).

    `warmup` untimed calls of each first; then `repeats` rounds, each calling every callable
    once, the order rotated by one per round when `rotate`. `device`: a torch device or string;
    "cuda..." makes the timer synchronise around each call."""
    sync = _sync_for(device)
    names = list(fns)
    for _ in range(warmup):
        for k in names:
            fns[k]()
    if sync:
        sync()
    t = Timings(wall={k: [] for k in names}, cpu={k: [] for k in names}, load_before=load_average())
    for r in range(repeats):
        order = names[r % len(names):] + names[:r % len(names)] if rotate else names
        for k in order:
            w, c = time_call(fns[k], sync)
            t.wall[k].append(w)
            t.cpu[k].append(c)
    t.load_after = load_average()
    return t


def measure(fn: Callable[[], object], repeats: int, warmup: int = 1, device=None, name: str = "run") -> Timings:
    """One callable (a one-name `interleaved`)."""
    return interleaved({name: fn}, repeats, warmup, device)


# ---------------------------------------------------------------------------------------------
# output

def _fmt(v, digits: int) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return str(v)
    if isinstance(v, int):
        return f"{v:,}" if abs(v) >= 10000 else str(v)
    if isinstance(v, float):
        return f"{v:.{digits}f}"
    return str(v)


def table(headers: Sequence[str], rows: Iterable[Sequence], digits: int = 2) -> str:
    """A markdown table (floats with `digits` decimals, None as '-')."""
    lines = ["| " + " | ".join(map(str, headers)) + " |", "|" + "---|" * len(headers)]
    for r in rows:
        lines.append("| " + " | ".join(_fmt(v, digits) for v in r) + " |")
    return "\n".join(lines)


def _clean(o):
    """JSON-safe copy: numpy scalars/arrays and tuples become Python values, NaN stays (json allows it)."""
    if isinstance(o, Mapping):
        return {str(k): _clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_clean(v) for v in o]
    if hasattr(o, "tolist") and not isinstance(o, (str, bytes)):
        return _clean(o.tolist())
    if isinstance(o, Path):
        return str(o)
    return o


def write_result(name: str, rows: list[dict], run: dict, extra: Mapping | None = None,
                 out_dir: Path | str | None = None) -> Path:
    """Write benchmarks/results/NAME.json (or OUT_DIR/NAME.json): {"run": record + end load and
    duration, "rows": rows, **extra}. Written to a temporary file and renamed, so a crashed run
    leaves the previous file intact."""
    run = dict(run)
    t0 = run.pop("_t0", None)
    run["load_average_end"] = load_average()
    if t0 is not None:
        run["duration_s"] = round(time.perf_counter() - t0, 2)
    doc = {"run": run, "rows": rows, **(extra or {})}
    out = Path(out_dir) if out_dir is not None else RESULTS
    out.mkdir(parents=True, exist_ok=True)
    p = out / f"{name}.json"
    tmp = p.with_name(p.name + ".tmp")
    tmp.write_text(json.dumps(_clean(doc), indent=2) + "\n")
    os.replace(tmp, p)
    return p
