"""Validate compressed RLE strings without decoding them.

pycocotools decodes a counts string whose runs do not sum to h*w into garbage (or past
its buffer), so files are checked first. The check parses all strings of a file at once
with numpy, following pycocotools' rleFrString: 5-bit groups (0x20 = more follows, 0x10 in
the last char = negative), and the delta coding of runs (r_m = x_m + r_{m-2} for m > 2).
"""

from __future__ import annotations

import numpy as np


def rle_totals(counts: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """Per string: (sum of runs, whether every run is >= 0 and every char is valid)."""
    n = len(counts)
    if n == 0:
        return np.zeros(0, np.int64), np.zeros(0, bool)
    counts = [c.decode("latin-1") if isinstance(c, bytes) else c for c in counts]
    lens = np.fromiter(map(len, counts), dtype=np.int64, count=n)
    ok = np.ones(n, dtype=bool)
    totals = np.zeros(n, np.int64)
    joined = "".join(counts).encode("latin-1", errors="replace")
    if not joined:
        return totals, ok
    buf = np.frombuffer(joined, dtype=np.uint8)
    cum = np.cumsum(lens)
    bad = np.flatnonzero((buf < 48) | (buf > 111))
    if len(bad):
        ok[np.searchsorted(cum, bad, side="right")] = False
    c = buf - np.uint8(48)  # wraps for bad chars; those strings are already flagged
    ends = (c & 0x20) == 0
    nonempty = lens > 0
    str_end = cum[nonempty] - 1
    ok[np.flatnonzero(nonempty)[~ends[str_end]]] = False  # string ends inside a group
    ends[str_end] = True  # parse up to the string end regardless
    end_idx = np.flatnonzero(ends)
    ng = len(end_idx)
    start_idx = np.empty(ng, np.int64)
    start_idx[0] = 0
    start_idx[1:] = end_idx[:-1] + 1
    glen = end_idx - start_idx + 1
    low = (c & 0x1F).astype(np.int64)
    x = low[start_idx]
    for k in range(1, int(glen.max())):
        m = np.flatnonzero(glen > k)
        x[m] |= low[start_idx[m] + k] << (5 * k)
    neg = (c[end_idx] & 0x10) != 0
    x[neg] -= np.int64(1) << (5 * glen[neg])
    gs = np.searchsorted(cum, end_idx, side="right")  # string of each group (sorted)
    first = np.searchsorted(gs, np.arange(n))
    idx = np.arange(ng) - first[gs]
    odd = (idx & 1) == 1
    even = ~odd & (idx >= 2)
    co = np.cumsum(np.where(odd, x, 0))
    ce = np.cumsum(np.where(even, x, 0))
    co0 = np.concatenate([[0], co])[first[gs]]
    ce0 = np.concatenate([[0], ce])[first[gs]]
    runs = np.where(odd, co - co0, np.where(even, ce - ce0, x))
    if (runs < 0).any():
        ok[np.unique(gs[runs < 0])] = False
    totals = np.bincount(gs, weights=runs, minlength=n).astype(np.int64)
    return totals, ok
