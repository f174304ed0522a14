"""Vectorised pieces of one association step: box-cropped masks, pairwise mask IoU with a
per-track shift, the centre-of-mass gate, the similarity matrix and the Hungarian solve.

Masks are held as tight box crops (bool arrays) plus their integer box, so the IoU of a
detection and a (motion-shifted) track mask only touches the pixels of the boxes' overlap,
and pairs whose boxes do not overlap (most of them) cost one vectorised comparison.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

from motskit.data import masks as mk

INVALID = 1e9


def frame_crops(bitmaps: np.ndarray, boxes: np.ndarray):
    """Full-frame masks + boxes -> (crops, int boxes (N, 4), areas (N,), centres (N, 2) (x, y)).

    Crops are views of `bitmaps` inside each tight box; centres are the masks' centres of
    mass R(C) (mean column, mean row); empty masks get area 0 and centre NaN.
    """
    n = len(bitmaps)
    ib = np.zeros((n, 4), dtype=np.int64)
    if n:
        ib[:] = np.round(boxes).astype(np.int64)
    crops = []
    areas = np.zeros(n, dtype=np.int64)
    centres = np.full((n, 2), np.nan, dtype=np.float64)
    for k in range(n):
        x0, y0, x1, y1 = ib[k]
        c = bitmaps[k, y0:y1, x0:x1]
        crops.append(c)
        if c.size:
            rows = np.count_nonzero(c, axis=1)
            a = int(rows.sum())
            areas[k] = a
            if a:
                cols = np.count_nonzero(c, axis=0)
                centres[k, 0] = x0 + (cols @ np.arange(c.shape[1])) / a
                centres[k, 1] = y0 + (rows @ np.arange(c.shape[0])) / a
    return crops, ib, areas, centres


def boxes_of(det) -> np.ndarray:
    """Tight boxes of a Detections without forcing an RLE encode or a full-bitmap scan twice."""
    if det.rles is not None:
        return mk.rle_boxes(det.rles)
    return mk.mask_boxes(det.bitmaps)


def pairwise_iou(
    crops_a, boxes_a, areas_a, crops_b, boxes_b, areas_b, shift_b=None, candidates=None
) -> np.ndarray:
    """IoU of masks a_i and b_j, with b_j moved by the integer shift_b[j] = (dx, dy).

    candidates: optional (Na, Nb) bool; IoU is computed only there (0 elsewhere).
    """
    na, nb = len(crops_a), len(crops_b)
    out = np.zeros((na, nb), dtype=np.float64)
    if na == 0 or nb == 0:
        return out
    bb = boxes_b.copy()
    if shift_b is not None:
        s = np.asarray(shift_b, dtype=np.int64)
        bb[:, [0, 2]] += s[:, :1]
        bb[:, [1, 3]] += s[:, 1:2]
    ix0 = np.maximum(boxes_a[:, None, 0], bb[None, :, 0])
    iy0 = np.maximum(boxes_a[:, None, 1], bb[None, :, 1])
    ix1 = np.minimum(boxes_a[:, None, 2], bb[None, :, 2])
    iy1 = np.minimum(boxes_a[:, None, 3], bb[None, :, 3])
    hit = (ix1 > ix0) & (iy1 > iy0)
    if candidates is not None:
        hit &= candidates
    for i, j in zip(*np.nonzero(hit)):
        x0, y0, x1, y1 = ix0[i, j], iy0[i, j], ix1[i, j], iy1[i, j]
        ax, ay = boxes_a[i, 0], boxes_a[i, 1]
        bx, by = bb[j, 0], bb[j, 1]
        inter = np.count_nonzero(
            crops_a[i][y0 - ay:y1 - ay, x0 - ax:x1 - ax] & crops_b[j][y0 - by:y1 - by, x0 - bx:x1 - bx]
        )
        if inter:
            out[i, j] = inter / (areas_a[i] + areas_b[j] - inter)
    return out


def embedding_distance(a: np.ndarray | None, b: np.ndarray | None) -> np.ndarray | None:
    """(Na, D), (Nb, D) -> (Na, Nb) Euclidean distances; None when either side lacks them."""
    if a is None or b is None:
        return None
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    d2 = (a * a).sum(1)[:, None] + (b * b).sum(1)[None, :] - 2.0 * a @ b.T
    return np.sqrt(np.maximum(d2, 0.0))


def similarity(p, iou: np.ndarray, emb_dist: np.ndarray | None, centre_dist_norm: np.ndarray | None):
    """sim = s * (o - D) + w * IoU - centre_weight * centre distance / size (D = 0 without
    embeddings), with p a ClassParams."""
    d = 0.0 if emb_dist is None else emb_dist
    sim = p.emb_scale * (p.emb_offset - d) + p.iou_weight * iou
    if p.centre_weight and centre_dist_norm is not None:
        sim = sim - p.centre_weight * centre_dist_norm
    return sim


def solve(sim: np.ndarray, valid: np.ndarray) -> list[tuple[int, int]]:
    """Hungarian assignment maximising total similarity over valid pairs only.

    Invalid pairs get a prohibitive cost and are dropped after the assignment (as PointTrack
    does), so the result never contains one. Deterministic for equal inputs.
    """
    if sim.size == 0 or not valid.any():
        return []
    # only rows/cols with at least one valid pair take part (smaller problem, same optimum)
    rows = np.flatnonzero(valid.any(1))
    cols = np.flatnonzero(valid.any(0))
    s = sim[np.ix_(rows, cols)]
    v = valid[np.ix_(rows, cols)]
    cost = np.where(v, -s, INVALID)
    r, c = linear_sum_assignment(cost)
    keep = v[r, c]
    return [(int(rows[a]), int(cols[b])) for a, b in zip(r[keep], c[keep])]
