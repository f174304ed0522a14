"""Writing files so that a reader never sees a half-written one.

`atomic_write(path)` is the one tmp-and-rename helper: it yields a temporary path next to
`path` (same folder, so the rename is atomic), and renames it over `path` only when the
block finishes without an exception; on an exception the temporary file is removed.

`PartialFile(path)` is for outputs written while the work runs (frame by frame): lines go
to `<path>.partial` (appended and flushed, so a crash keeps what was done), and
`commit()` renames it to `path` when the work is complete. A `.partial` file is never
taken for a finished output.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path

PARTIAL = ".partial"


@contextlib.contextmanager
def atomic_write(path) -> Iterator[Path]:
    """with atomic_write(p) as tmp: write tmp (any way: torch.save, write_text, ...)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def atomic_write_text(path, text: str, encoding: str = "utf-8") -> Path:
    with atomic_write(path) as tmp:
        tmp.write_text(text, encoding=encoding)
    return Path(path)


def partial_path(path) -> Path:
    path = Path(path)
    return path.with_name(path.name + PARTIAL)


class PartialFile:
    """A text file written line by line to `<path>.partial`, renamed to `path` by commit()."""

    def __init__(self, path, encoding: str = "utf-8"):
        self.path = Path(path)
        self.partial = partial_path(self.path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f = open(self.partial, "w", encoding=encoding, newline="\n")
        self.lines = 0

    def write_lines(self, lines) -> None:
        """Append lines (without newlines) and flush them to the file."""
        lines = list(lines)
        if lines:
            self._f.write("".join(s + "\n" for s in lines))
            self.lines += len(lines)
        self._f.flush()

    def close(self) -> None:
        if not self._f.closed:
            self._f.close()

    def commit(self) -> Path:
        """The work is complete: `<path>.partial` becomes `path`."""
        self.close()
        os.replace(self.partial, self.path)
        return self.path

    def __enter__(self) -> "PartialFile":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        # on error the .partial file stays (what was done is kept, visibly unfinished)
        self.close()


def torch_load(path, what: str = "checkpoint", trust: bool = False, allow_numpy: bool = False):
    """torch.load that only unpickles tensors and plain data (weights_only=True); a file
    that needs more is refused with an error saying why, since unpickling it could run any
    code. trust=True: a full unpickle, with a warning (only for files you trust).
    allow_numpy: also accept numpy arrays / dtypes / RNG state (plain data, no code)."""
    import warnings

    import torch

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: {what} not found")
    if trust:
        warnings.warn(f"{path}: full unpickle of the {what} (--trust): this runs any code the file holds",
                      stacklevel=2)
    try:
        if allow_numpy and not trust:
            import numpy as np

            safe = [np._core.multiarray._reconstruct, np.ndarray, np.dtype, type(np.dtype(np.uint32)),
                    type(np.dtype(np.float64)), type(np.dtype(np.int64))]
            with torch.serialization.safe_globals(safe):
                return torch.load(path, map_location="cpu", weights_only=True)
        return torch.load(path, map_location="cpu", weights_only=not trust)
    except Exception as e:  # noqa: BLE001 - corrupt file, wrong format, refused pickle
        text = str(e)
        import re

        m = re.search(r"GLOBAL ([\w.]+)", text)
        if m:  # a pickled reference to a function or class: refused (it could run code)
            detail = f"it would call {m.group(1)}"
            raise ValueError(
                f"{path}: refused to load the {what}: it holds more than tensors and plain data "
                f"({detail}), and unpickling it could run any code. If you trust the file, rerun with --trust"
            ) from None
        w = re.search(r"WeightsUnpickler error:\s*(.+)", text)
        first = w.group(1).strip() if w else (text.strip().splitlines()[0] if text.strip() else "")
        raise ValueError(f"{path}: cannot read the {what}: not a torch checkpoint or damaged "
                         f"({type(e).__name__}: {first})") from None
