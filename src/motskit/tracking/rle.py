"""Box crops, areas and centres of mass straight from compressed RLEs (pycocotools' string
format), without decoding any mask to a full frame.

A full-frame decode writes h x w bytes per mask and then a transposed copy (the bulk of an
update fed RLEs); the run lengths of a mask tell its box, and filling only the box's columns
costs (box width x h) bytes. Same results as decoding (a test compares them).
"""

from __future__ import annotations

import numpy as np


def counts(s: str | bytes) -> np.ndarray:
    """Run lengths of a compressed RLE string (alternating 0s and 1s, column-major, 0s first).

    pycocotools' format: each value is written in 5-bit groups, low first, a set 0x20 bit
    meaning "more groups", the last group's 0x10 bit the sign; from the third value on, the
    value is stored as its difference to the value two places before it.
    """
    b = np.frombuffer(s if isinstance(s, bytes) else s.encode("ascii"), np.uint8).astype(np.int64) - 48
    if not len(b):
        return np.zeros(0, np.int64)
    last = (b & 0x20) == 0
    starts = np.flatnonzero(np.concatenate([[True], last[:-1]]))
    k = np.arange(len(b)) - np.repeat(starts, np.diff(np.append(starts, len(b))))
    d = np.add.reduceat((b & 0x1F) << (5 * k), starts)
    ends = np.flatnonzero(last)
    neg = (b[ends] & 0x10) != 0
    d[neg] -= np.left_shift(1, 5 * (k[ends[neg]] + 1))
    out = d.copy()
    out[1::2] = np.cumsum(d[1::2])  # x[m] = d[m] + x[m - 2] from m = 3 on
    out[2::2] = np.cumsum(d[2::2])
    return out


def crop(rle: dict):
    """-> (bool crop (y1 - y0, x1 - x0), box (x0, y0, x1, y1) exclusive, area); empty masks
    give a (0, 0) crop, box zeros and area 0."""
    h = int(rle["size"][0])
    c = rle["counts"]
    runs = counts(c) if isinstance(c, (str, bytes)) else np.asarray(c, dtype=np.int64)
    ends = np.cumsum(runs)
    s, e = ends[0::2][: len(runs) // 2], ends[1::2]  # ones runs [s, e), column-major
    keep = e > s
    s, e = s[keep], e[keep]
    if not len(s):
        return np.zeros((0, 0), bool), np.zeros(4, np.int64), 0
    area = int((e - s).sum())
    col, c1 = s // h, (e - 1) // h
    span = np.flatnonzero(col != c1)
    if len(span):  # runs that continue into the next column: one segment per column
        cuts = [np.arange(col[i] + 1, c1[i] + 1) * h for i in span]
        s = np.sort(np.concatenate([s] + cuts))
        e = np.sort(np.concatenate([e] + cuts))
        col = s // h
    r0, r1 = s - col * h, e - col * h
    x0, x1 = int(col[0]), int(col[-1]) + 1
    y0, y1 = int(r0.min()), int(r1.max())
    bh = y1 - y0
    diff = np.zeros((x1 - x0) * (bh + 1), np.int8)
    base = (col - x0) * (bh + 1) - y0
    diff[base + r0] = 1
    diff[base + r1] -= 1
    m = np.cumsum(diff.reshape(x1 - x0, bh + 1)[:, :bh], axis=1, dtype=np.int8).view(bool).T
    return np.ascontiguousarray(m), np.array([x0, y0, x1, y1], np.int64), area


def crops(rles: list[dict]):
    """-> (crops, int boxes (N, 4), areas (N,), centres (N, 2) (x, y), NaN where empty), the
    same as motskit.tracking.association.frame_crops on the decoded masks."""
    n = len(rles)
    out, boxes, areas = [], np.zeros((n, 4), np.int64), np.zeros(n, np.int64)
    cen = np.full((n, 2), np.nan)
    for k, r in enumerate(rles):
        m, b, a = crop(r)
        out.append(m)
        boxes[k], areas[k] = b, a
        if a:
            u = m.view(np.uint8)
            cen[k, 0] = b[0] + (u.sum(0, dtype=np.int64) @ np.arange(m.shape[1])) / a
            cen[k, 1] = b[1] + (u.sum(1, dtype=np.int64) @ np.arange(m.shape[0])) / a
    return out, boxes, areas, cen
