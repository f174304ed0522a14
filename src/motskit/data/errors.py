"""Errors raised on bad input, always naming where the problem is."""

from __future__ import annotations


class MOTSFormatError(ValueError):
    """Invalid MOTS data; the message names the file, line and/or frame."""

    def __init__(self, message: str, path=None, line: int | None = None, frame: int | None = None):
        where = []
        if path is not None:
            where.append(str(path))
        if line is not None:
            where.append(f"line {line}")
        if frame is not None:
            where.append(f"frame {frame}")
        self.path, self.line, self.frame = path, line, frame
        super().__init__(f"{': '.join([', '.join(where)] if where else [])}{': ' if where else ''}{message}")
