"""Validate compressed RLE strings without decoding them.

pycocotools decodes a counts string whose runs do not sum to h*w into garbage (or past
its buffer), so files are checked first. The check parses all strings of a file at once
with numpy: LEB128-like 5-bit groups, sign extension, and the delta coding of runs
(x_i += x_{i-2} for i > 2).
"""

from __future__ import annotations

import numpy as np


def rle_totals(counts: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """Per string: (sum of runs, whether every run is >= 0 and every char is valid)."""
    n = len(counts)
    if n == 0:
        return np.zeros(0, np.int64), np.zeros(0, bool)
    lens = np.fromiter((len(s) for s in counts), dtype=np.int64, count=n)
    buf = np.frombuffer("".join(counts).encode("latin-1"), dtype=np.uint8).astype(np.int64)
    string_of_char = np.repeat(np.arange(n), lens)
    ok = np.ones(n, dtype=bool)
    if len(buf) == 0:
        return np.zeros(n, np.int64), ok
    bad_char = (buf < 48) | (buf > 111)
    if bad_char.any():
        ok[np.unique(string_of_char[bad_char])] = False
    c = buf - 48
    more = (c & 0x20) != 0
    # A group ends where `more` is 0; a string must end at a group end.
    ends = ~more
    str_end = np.cumsum(lens) - 1
    valid_len = lens > 0
    bad_tail = np.zeros(n, bool)
    bad_tail[valid_len] = more[str_end[valid_len]]
    ok &= ~bad_tail
    ends[str_end[valid_len]] = True  # force group ends at string ends for parsing
    group = np.concatenate([[0], np.cumsum(ends)[:-1]])
    starts = np.concatenate([[True], ends[:-1]])
    pos_in_group = np.arange(len(c)) - np.maximum.accumulate(np.where(starts, np.arange(len(c)), 0))
    vals = (c & 0x1F) << (5 * pos_in_group)
    ng = int(group[-1]) + 1
    x = np.bincount(group, weights=vals, minlength=ng).astype(np.int64)
    # Sign extension from the last char of each group.
    last_pos = pos_in_group[ends]
    last_c = c[ends]
    neg = (last_c & 0x10) != 0
    x = np.where(neg, x - (np.int64(1) << (5 * (last_pos + 1))), x)
    group_string = string_of_char[ends]
    first_group = np.searchsorted(group_string, np.arange(n))
    idx = np.arange(ng) - first_group[group_string]
    # Delta coding: for i > 2, x_i += x_{i-2}; chains per (string, parity) from i=1 / i=2.
    chained = idx >= 1
    key = group_string * 2 + (idx & 1)
    sel = np.nonzero(chained)[0]
    xs = x[sel]
    k = key[sel]
    # sel is sorted by group index, but keys interleave parities; sort stably by key.
    order = np.argsort(k, kind="stable")
    ks = k[order]
    cs = np.cumsum(xs[order])
    seg_start = np.concatenate([[True], ks[1:] != ks[:-1]]) if len(ks) else np.zeros(0, bool)
    seg_first = np.maximum.accumulate(np.where(seg_start, np.arange(len(ks)), 0))
    base = np.where(seg_first > 0, cs[seg_first - 1], 0) if len(ks) else cs
    runs = np.empty_like(xs)
    runs[order] = cs - base
    full = x.copy()
    full[sel] = runs
    if (full < 0).any():
        ok[np.unique(group_string[full < 0])] = False
    totals = np.bincount(group_string, weights=full, minlength=n).astype(np.int64)
    return totals, ok
