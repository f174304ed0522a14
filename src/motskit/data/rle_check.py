"""Validate compressed RLE strings without decoding them.

pycocotools decodes a counts string whose runs do not sum to h*w into garbage (or past
its buffer), so files are checked first. The check parses all strings of a file at once
with numpy, following pycocotools' rleFrString: 5-bit groups (0x20 = more follows, 0x10 in
the last char = negative), and the delta coding of runs (r_m = x_m + r_{m-2} for m > 2).
"""

from __future__ import annotations

import numpy as np


CHUNK_CHARS = 1 << 18  # strings are processed in batches of about this many chars (cache-sized)


def rle_totals(counts: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """Per string: (sum of runs, whether every run is >= 0 and every char is valid)."""
    n = len(counts)
    lens = np.fromiter(map(len, counts), dtype=np.int64, count=n)
    if n == 0 or lens.sum() <= CHUNK_CHARS:
        return _rle_totals(counts)
    cum = np.cumsum(lens)
    totals = np.zeros(n, np.int64)
    ok = np.zeros(n, bool)
    a = 0
    while a < n:
        start = int(cum[a - 1]) if a else 0
        b = max(a + 1, int(np.searchsorted(cum, start + CHUNK_CHARS, side="right")))
        totals[a:b], ok[a:b] = _rle_totals(counts[a:b])
        a = b
    return totals, ok


def rle_runs(counts: list) -> tuple[np.ndarray, np.ndarray]:
    """Run lengths of compressed RLE strings (the parser of rle_totals, no validation):
    (runs (R,) int64 concatenated over the strings, string index (R,) of each run)."""
    out = []
    _rle_totals(counts, out)
    if not out:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    return out[0]


def _rle_totals(counts: list, runs_out: list | None = None) -> tuple[np.ndarray, np.ndarray]:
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
    c = buf - np.uint8(48)
    ends = (c & 0x20) == 0
    ne = np.flatnonzero(lens > 0)
    str_end = cum[ne] - 1
    ok[ne[~ends[str_end]]] = False
    ends[str_end] = True
    end_idx = np.flatnonzero(ends).astype(np.int32)
    ng = len(end_idx)
    # group lengths from consecutive ends
    glen = np.empty(ng, np.int32)
    glen[0] = end_idx[0] + 1
    np.subtract(end_idx[1:], end_idx[:-1], out=glen[1:])
    gmax = int(glen.max())
    wide = gmax > 6
    dt = np.int64 if wide else np.int32
    low = (c & np.uint8(0x1F)).astype(dt)
    start_idx = end_idx - (glen - 1)
    x = low[start_idx]
    for k in range(1, gmax):
        m = np.flatnonzero(glen > k)
        x[m] |= low[start_idx[m] + k] << (5 * k)
    negm = (c[end_idx] & np.uint8(0x10)) != 0
    x -= negm.astype(dt) << (5 * glen).astype(dt)  # sign extension of negative groups
    x = x.astype(np.int64, copy=False)
    # string (non-empty index) of each group, and the group index within its string
    sc = np.repeat(np.arange(len(ne), dtype=np.int32), lens[ne])
    gs = sc[end_idx]
    cnt = np.bincount(gs, minlength=len(ne))
    first = np.zeros(len(ne), np.int64)
    np.cumsum(cnt[:-1], out=first[1:])
    first_g = first[gs]
    idx = np.arange(ng) - first_g
    odd = (idx & 1).astype(bool)
    even = ~odd & (idx > 0)
    # per-chain prefix sums without compaction: masked cumsum minus its value before the string
    runs = x.copy()
    for sel in (odd, even):
        cs = np.cumsum(np.where(sel, x, 0))
        before = np.concatenate([[0], cs])[first_g]
        np.copyto(runs, cs - before, where=sel)
    if runs_out is not None:
        runs_out.append((runs, ne[gs].astype(np.int64)))
    neg = runs < 0
    anyneg = np.zeros(len(ne), bool)
    if neg.any():
        anyneg[np.unique(gs[neg])] = True
    totals[ne] = np.bincount(gs, weights=runs, minlength=len(ne)).astype(np.int64)
    ok[ne[anyneg]] = False
    return totals, ok
