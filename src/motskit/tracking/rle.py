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


def _seg_cumsum(v: np.ndarray, seg: np.ndarray) -> np.ndarray:
    """Cumulative sums of v restarting where the (sorted) segment label seg changes."""
    c = np.cumsum(v)
    if not len(v):
        return c
    first = np.flatnonzero(np.concatenate([[True], seg[1:] != seg[:-1]]))
    return c - np.repeat(c[first] - v[first], np.diff(np.append(first, len(v))))


def crops(rles: list[dict]):
    """-> (crops, int boxes (N, 4), areas (N,), centres (N, 2) (x, y), NaN where empty), the
    same as motskit.tracking.association.frame_crops on the decoded masks.

    All masks of a call are decoded together: the strings are parsed as one array (`counts`'
    rules, restarted per mask), the ones runs give boxes, areas and centres of mass directly,
    and every crop is filled in one shared buffer (a +1 / -1 per run, one cumulative sum)."""
    n = len(rles)
    boxes, areas = np.zeros((n, 4), np.int64), np.zeros(n, np.int64)
    cen = np.full((n, 2), np.nan)
    out = [np.zeros((0, 0), bool)] * n
    if not n:
        return out, boxes, areas, cen
    h = np.array([int(r["size"][0]) for r in rles], np.int64)
    strs = [r["counts"] for r in rles]
    if not all(isinstance(c, (str, bytes)) for c in strs):  # uncompressed counts: one at a time
        for k, r in enumerate(rles):
            m, b, a = crop(r)
            out[k], boxes[k], areas[k] = m, b, a
            if a:
                u = m.view(np.uint8)
                cen[k, 0] = b[0] + (u.sum(0, dtype=np.int64) @ np.arange(m.shape[1])) / a
                cen[k, 1] = b[1] + (u.sum(1, dtype=np.int64) @ np.arange(m.shape[0])) / a
        return out, boxes, areas, cen
    raw = [c if isinstance(c, bytes) else c.encode("ascii") for c in strs]
    lens = np.array([len(c) for c in raw], np.int64)
    b = np.frombuffer(b"".join(raw), np.uint8).astype(np.int64) - 48
    if not len(b):
        return out, boxes, areas, cen
    # values: groups of 5-bit digits (every string ends a group), as in `counts`
    last = (b & 0x20) == 0
    starts = np.flatnonzero(np.concatenate([[True], last[:-1]]))
    glen = np.diff(np.append(starts, len(b)))
    k = np.arange(len(b)) - np.repeat(starts, glen)
    d = np.add.reduceat((b & 0x1F) << (5 * k), starts)
    ends = np.flatnonzero(last)
    neg = (b[ends] & 0x10) != 0
    d[neg] -= np.left_shift(1, 5 * (k[ends[neg]] + 1))
    mask_of = np.repeat(np.arange(n), lens)[starts]  # mask of each value
    first = np.searchsorted(mask_of, np.arange(n))
    m = np.arange(len(d)) - first[mask_of]  # index of the value within its mask
    x = d.copy()
    for par in (1, 0):  # x[m] = d[m] + x[m - 2] from m = 3 on (odd m from 1, even m from 2)
        sel = np.flatnonzero((m % 2 == par) & (m >= 1))
        x[sel] = _seg_cumsum(d[sel], mask_of[sel])
    pos = _seg_cumsum(x, mask_of)  # end of each run in its mask (column-major)
    # ones runs [pos of a zeros run, pos of the next value): odd m
    one = np.flatnonzero(m % 2 == 1)
    e, s_, rm = pos[one], pos[one] - x[one], mask_of[one]
    keep = e > s_
    e, s_, rm = e[keep], s_[keep], rm[keep]
    if not len(e):
        return out, boxes, areas, cen
    hh = h[rm]
    col, c1 = s_ // hh, (e - 1) // hh
    span = np.flatnonzero(col != c1)
    if len(span):  # runs that continue into the next column: one segment per column
        cut_m = np.concatenate([np.full(c1[i] - col[i], rm[i]) for i in span])
        cuts = np.concatenate([np.arange(col[i] + 1, c1[i] + 1) * hh[i] for i in span])
        mm = np.concatenate([rm, cut_m])
        s_, e = np.concatenate([s_, cuts]), np.concatenate([e, cuts])
        s_, e = s_[np.lexsort((s_, mm))], e[np.lexsort((e, mm))]  # runs of a mask are disjoint
        rm = np.sort(mm, kind="stable")
        hh = h[rm]
        col = s_ // hh
    r0, r1 = s_ - col * hh, e - col * hh
    has = np.flatnonzero(np.bincount(rm, minlength=n) > 0)
    seg = np.searchsorted(rm, has)
    x0 = np.minimum.reduceat(col, seg)
    x1 = np.maximum.reduceat(col, seg) + 1
    y0 = np.minimum.reduceat(r0, seg)
    y1 = np.maximum.reduceat(r1, seg)
    ln = r1 - r0
    a = np.add.reduceat(ln, seg)
    sx = np.add.reduceat(ln * col, seg)
    sy = np.add.reduceat((r0 + r1 - 1) * ln, seg) // 2
    boxes[has] = np.stack([x0, y0, x1, y1], 1)
    areas[has] = a
    cen[has, 0] = sx / a
    cen[has, 1] = sy / a
    bh = y1 - y0
    size = (x1 - x0) * (bh + 1)
    off = np.concatenate([[0], np.cumsum(size)[:-1]])
    j = np.searchsorted(has, rm)  # position of each run's mask in `has`
    base = off[j] + (col - x0[j]) * (bh[j] + 1) - y0[j]
    diff = np.zeros(int(size.sum()), np.int8)
    diff[base + r0] = 1
    diff[base + r1] = -1
    flat = np.cumsum(diff, dtype=np.int8).view(bool)
    for q, i in enumerate(has.tolist()):
        o, w_, hb = int(off[q]), int(x1[q] - x0[q]), int(bh[q])
        out[i] = np.ascontiguousarray(flat[o:o + w_ * (hb + 1)].reshape(w_, hb + 1)[:, :hb].T)
    return out, boxes, areas, cen
