"""Vectorised pieces of one association step: box-cropped masks, pairwise mask IoU with a
per-track shift, embedding distances and the Hungarian solve (the stages that use them are
in motskit.tracking.stages).

Masks are held as tight box crops (bool arrays) plus their integer box, so the IoU of a
detection and a (motion-shifted) track mask only touches the pixels of the boxes' overlap,
and pairs whose boxes do not overlap (most of them) cost one vectorised comparison.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

from motskit.data import masks as mk

INVALID = 1e9
# (x, y) columns repeated: a shift or corner (x, y) applied to both corners of a box (an array: a list
# index is converted on every use)
_XYXY = np.array([0, 1, 0, 1])


def frame_crops(bitmaps: np.ndarray, boxes: np.ndarray, index=None):
    """Full-frame masks + boxes -> (crops, int boxes (N, 4), areas (N,), centres (N, 2) (x, y)).

    index: which masks to take (default all), without copying the full-frame bitmaps.
    Crops are compact copies of `bitmaps` inside each tight box (as the RLE path gives: a
    track keeps its crop, and the IoU windows then read short rows, not rows a frame apart);
    centres are the masks' centres of mass R(C) (mean column, mean row); empty masks get area
    0 and centre NaN.
    """
    index = np.arange(len(bitmaps)) if index is None else np.asarray(index)
    n = len(index)
    ib = np.zeros((n, 4), dtype=np.int64)
    if n:
        ib[:] = np.round(boxes[index]).astype(np.int64)
    h, w = bitmaps.shape[1:]
    ar_w, ar_h = np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64)
    crops = []
    stats = np.zeros((n, 3), dtype=np.float64)  # area, sum of x, sum of y (crop coordinates)
    for k, (i, (x0, y0, x1, y1)) in enumerate(zip(index.tolist(), ib.tolist())):
        c = np.ascontiguousarray(bitmaps[i, y0:y1, x0:x1])
        crops.append(c)
        if c.size:
            u = c.view(np.uint8)  # integer row/column counts, no BLAS (threads cost more here)
            rows = u.sum(axis=1, dtype=np.uint32)
            cols = u.sum(axis=0, dtype=np.uint32)
            stats[k] = rows.sum(), cols @ ar_w[:x1 - x0], rows @ ar_h[:y1 - y0]
    areas = np.round(stats[:, 0]).astype(np.int64)
    with np.errstate(invalid="ignore", divide="ignore"):
        centres = np.stack([ib[:, 0] + stats[:, 1] / stats[:, 0], ib[:, 1] + stats[:, 2] / stats[:, 0]], axis=1) \
            if n else np.zeros((0, 2))
    return crops, ib, areas, centres


def boxes_of(det) -> np.ndarray:
    """Tight boxes of a Detections (cached on it): from the RLEs when present (no decode),
    else from the bitmaps; never forces an RLE encode."""
    if "boxes" not in det._cache:
        det._cache["boxes"] = mk.rle_boxes(det.rles) if det.rles is not None else mk.mask_boxes(det.bitmaps)
    return det._cache["boxes"]


def _windows(box: np.ndarray, crop_boxes: np.ndarray) -> list:
    """Boxes (P, 4) (x0, y0, x1, y1) in the coordinates of crops with boxes crop_boxes (P, 4)
    -> P [x0, y0, x1, y1] lists of plain ints (slicing with them is cheaper than with numpy ints)."""
    return (box - crop_boxes[:, _XYXY]).tolist()


def pairwise_iou(crops_a, boxes_a, areas_a, crops_b, boxes_b, areas_b, shift_b=None, candidates=None) -> np.ndarray:
    """IoU of masks a_i and b_j, with b_j moved by the integer shift_b[j] = (dx, dy).

    candidates: optional (Na, Nb) bool; IoU is computed only there (0 elsewhere).
    The pairs are taken one by one on plain ints: the candidates a stage's gates leave mostly
    overlap, so each costs its two window slices anyway, and a vectorised box test would add
    ~25 numpy calls on tiny arrays per call.
    """
    na, nb = len(crops_a), len(crops_b)
    out = np.zeros((na, nb), dtype=np.float64)
    if na == 0 or nb == 0:
        return out
    if candidates is None:
        ii, jj = np.divmod(np.arange(na * nb), nb)
    else:
        ii, jj = np.nonzero(candidates)
        if not len(ii):
            return out
    if shift_b is not None:
        boxes_b = boxes_b + np.asarray(shift_b, dtype=np.int64)[:, _XYXY]
    ba, bb, aa, ab = boxes_a.tolist(), boxes_b.tolist(), areas_a.tolist(), areas_b.tolist()
    cnz = np.count_nonzero
    for i, j in zip(ii.tolist(), jj.tolist()):
        ax0, ay0, ax1, ay1 = ba[i]
        bx0, by0, bx1, by1 = bb[j]
        x0 = ax0 if ax0 > bx0 else bx0  # the boxes' overlap (no overlap: IoU 0)
        x1 = ax1 if ax1 < bx1 else bx1
        if x1 <= x0:
            continue
        y0 = ay0 if ay0 > by0 else by0
        y1 = ay1 if ay1 < by1 else by1
        if y1 <= y0:
            continue
        inter = cnz(crops_a[i][y0 - ay0:y1 - ay0, x0 - ax0:x1 - ax0] & crops_b[j][y0 - by0:y1 - by0, x0 - bx0:x1 - bx0])
        union = aa[i] + ab[j] - inter
        out[i, j] = inter / (union if union > 1 else 1)  # exact integers, one correctly rounded division
    return out


def resolve_overlaps(crops, boxes, scores) -> dict[int, np.ndarray]:
    """Make masks disjoint, higher score wins (ties: lower index), on crops only.

    Returns {index: new crop} for the masks that lost pixels (the others are unchanged);
    same rule as motskit.data.masks.make_disjoint.
    """
    n = len(crops)
    out: dict[int, np.ndarray] = {}
    if n < 2:
        return out
    ix0 = np.maximum(boxes[:, None, 0], boxes[None, :, 0])
    iy0 = np.maximum(boxes[:, None, 1], boxes[None, :, 1])
    ix1 = np.minimum(boxes[:, None, 2], boxes[None, :, 2])
    iy1 = np.minimum(boxes[:, None, 3], boxes[None, :, 3])
    order = np.argsort(-np.asarray(scores, dtype=np.float64), kind="stable")
    rank = np.empty(n, dtype=np.int64)
    rank[order] = np.arange(n)
    # only a higher-ranked j takes pixels from i (this also excludes i == j)
    hit = (ix1 > ix0) & (iy1 > iy0) & (rank[None, :] < rank[:, None])
    ii, jj = np.nonzero(hit)
    if not len(ii):
        return out
    box = np.stack([ix0[ii, jj], iy0[ii, jj], ix1[ii, jj], iy1[ii, jj]], 1)
    wi, wj = _windows(box, boxes[ii]), _windows(box, boxes[jj])
    for i, j, (a0, a1, a2, a3), (b0, b1, b2, b3) in zip(ii.tolist(), jj.tolist(), wi, wj):
        ci = out.get(i, crops[i])
        both = ci[a1:a3, a0:a2] & crops[j][b1:b3, b0:b2]
        if np.count_nonzero(both):
            if i not in out:
                ci = out[i] = crops[i].copy()
            ci[a1:a3, a0:a2] &= ~both
    return out


def embedding_distance(a: np.ndarray | None, b: np.ndarray | None) -> np.ndarray | None:
    """(Na, D), (Nb, D) -> (Na, Nb) Euclidean distances; None when either side lacks them."""
    if a is None or b is None:
        return None
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    d2 = (a * a).sum(1)[:, None] + (b * b).sum(1)[None, :] - 2.0 * a @ b.T
    return np.sqrt(np.maximum(d2, 0.0))


def alone(valid: np.ndarray) -> np.ndarray:
    """Valid pairs that are the only valid pair in their row and in their column."""
    return _alone_counts(valid)[0]


def _alone_counts(valid: np.ndarray):
    """(`alone` of valid, valid pairs per row, per column)."""
    # np.add.reduce: the sums of .sum(), without its Python wrapper (a few us on each call)
    nr, nc = np.add.reduce(valid, 1), np.add.reduce(valid, 0)
    return valid & (nr == 1)[:, None] & (nc == 1), nr, nc


def solve(sim: np.ndarray, valid: np.ndarray, cost_limit: float = 0.0) -> list[tuple[int, int]]:
    """Hungarian assignment maximising total similarity over valid pairs only.

    Invalid pairs get a prohibitive cost and are dropped after the assignment (as PointTrack
    does), so the result never contains one. cost_limit > 0: each row and column may also stay
    unmatched at cost cost_limit / 2 (ByteTrack's extended cost matrix), so a pair is taken
    only where its cost -sim helps the total against leaving both unmatched (cost_limit):
    one new object cannot push a chain of others onto the wrong tracks just to be matched.
    Deterministic for equal inputs.
    """
    if not valid.any():
        return []
    # a valid pair alone in its row and its column interacts with no other pair: take it
    # directly (if it beats staying unmatched), and solve the rest
    single, nr, nc = _alone_counts(valid)
    ar, ac = single.nonzero()
    # only rows/cols with a valid pair that is not single take part (smaller problem, same optimum)
    in_r, in_c = nr > 0, nc > 0
    in_r[ar] = False
    in_c[ac] = False
    if cost_limit > 0:
        ok = -sim[ar, ac] < cost_limit
        ar, ac = ar[ok], ac[ok]
    out = list(zip(ar.tolist(), ac.tolist()))
    rows = in_r.nonzero()[0]
    if not len(rows):
        return out
    cols = in_c.nonzero()[0]
    v = valid.take(rows, 0).take(cols, 1)  # (no single pair is left in these rows and columns)
    cost = np.where(v, -sim.take(rows, 0).take(cols, 1), INVALID)
    if cost_limit > 0:
        n, k = cost.shape
        big = np.full((n + k, k + n), INVALID)
        big[:n, :k] = cost
        big[np.arange(n), k + np.arange(n)] = cost_limit / 2.0
        big[n + np.arange(k), np.arange(k)] = cost_limit / 2.0
        big[n:, k:] = 0.0
        r, c = linear_sum_assignment(big)
        inner = (r < n) & (c < k)
        r, c = r[inner], c[inner]
    else:
        r, c = linear_sum_assignment(cost)
    keep = v[r, c]
    return sorted(out + list(zip(rows[r[keep]].tolist(), cols[c[keep]].tolist())))
