"""Mask helpers on top of pycocotools RLE: encode/decode, boxes, areas, centres, IoU.

Bitmaps are (N, H, W) bool arrays; RLEs are pycocotools dicts with `size` [h, w] and
`counts` (bytes or str). Everything is vectorised over the N masks of a frame.
"""

from __future__ import annotations

import numpy as np
from pycocotools import mask as mask_utils


def encode(masks: np.ndarray) -> list[dict]:
    """(N, H, W) or (H, W) bool/uint8 bitmaps -> list of compressed RLEs (str counts)."""
    masks = np.asarray(masks)
    if masks.ndim == 2:
        masks = masks[None]
    if masks.shape[0] == 0:
        return []
    arr = np.asfortranarray(masks.transpose(1, 2, 0).astype(np.uint8))
    rles = mask_utils.encode(arr)
    for r in rles:
        if isinstance(r["counts"], bytes):
            r["counts"] = r["counts"].decode("ascii")
    return rles


def decode(rles: list[dict], size: tuple[int, int] | None = None) -> np.ndarray:
    """List of RLEs -> (N, H, W) bool. `size` (h, w) is needed only when the list is empty."""
    if len(rles) == 0:
        if size is None:
            raise ValueError("decode of an empty RLE list needs size=(h, w)")
        return np.zeros((0, *size), dtype=bool)
    out = mask_utils.decode(list(rles))
    return np.ascontiguousarray(out.transpose(2, 0, 1)).astype(bool)


def rle_area(rles: list[dict]) -> np.ndarray:
    """Pixel count of each RLE. In chunks of 255: pycocotools 2.0.11's `area` raises
    OverflowError on a list of more than 255 RLEs (it sizes its output with a uint8)."""
    if not rles:
        return np.zeros(0, dtype=np.int64)
    rles = list(rles)
    return np.concatenate([np.asarray(mask_utils.area(rles[i:i + 255]), dtype=np.int64).reshape(-1)
                           for i in range(0, len(rles), 255)])


def rle_boxes(rles: list[dict]) -> np.ndarray:
    """Tight boxes (x0, y0, x1, y1), exclusive upper bound, float32 (N, 4)."""
    if not rles:
        return np.zeros((0, 4), dtype=np.float32)
    xywh = np.asarray(mask_utils.toBbox(list(rles)), dtype=np.float32).reshape(-1, 4)
    xywh[:, 2:] += xywh[:, :2]
    return xywh


def rle_iou(a: list[dict], b: list[dict], crowd: bool = False) -> np.ndarray:
    """len(a) x len(b) IoU (or IoA of a when crowd=True)."""
    if len(a) == 0 or len(b) == 0:
        return np.zeros((len(a), len(b)), dtype=np.float64)
    out = mask_utils.iou(list(a), list(b), [crowd] * len(b))
    return np.asarray(out, dtype=np.float64).reshape(len(a), len(b))


def rle_merge(rles: list[dict]) -> dict:
    """Union of RLEs; the empty union is pycocotools' {'size': [0, 0]} (IoU 0 with anything)."""
    return mask_utils.merge(list(rles), intersect=False)


def mask_boxes(masks: np.ndarray) -> np.ndarray:
    """(N, H, W) bool -> (N, 4) float32 boxes (x0, y0, x1, y1), exclusive; zeros for empty."""
    n = masks.shape[0]
    out = np.zeros((n, 4), dtype=np.float32)
    if n == 0:
        return out
    rows = masks.any(axis=2)
    cols = masks.any(axis=1)
    nonempty = rows.any(axis=1)
    h, w = masks.shape[1:]
    y0 = rows.argmax(axis=1)
    y1 = h - rows[:, ::-1].argmax(axis=1)
    x0 = cols.argmax(axis=1)
    x1 = w - cols[:, ::-1].argmax(axis=1)
    out[:] = np.stack([x0, y0, x1, y1], axis=1)
    out[~nonempty] = 0
    return out


def mask_centres(masks: np.ndarray) -> np.ndarray:
    """Centres of mass (x, y) = mean pixel column and row, (N, 2) float32; NaN for empty."""
    n = masks.shape[0]
    if n == 0:
        return np.zeros((0, 2), dtype=np.float32)
    h, w = masks.shape[1:]
    area = masks.reshape(n, -1).sum(axis=1).astype(np.float64)
    ys = masks.sum(axis=2) @ np.arange(h, dtype=np.float64)
    xs = masks.sum(axis=1) @ np.arange(w, dtype=np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.stack([xs / area, ys / area], axis=1).astype(np.float32)


def make_disjoint(masks: np.ndarray, scores: np.ndarray) -> np.ndarray:
    """Resolve overlaps: pixels go to the highest-scoring mask (ties: lower index).

    Returns new (N, H, W) bool masks; callers drop those left empty.
    """
    n = masks.shape[0]
    if n <= 1:
        return masks.astype(bool, copy=True)
    order = np.argsort(-np.asarray(scores, dtype=np.float64), kind="stable")
    taken = np.zeros(masks.shape[1:], dtype=bool)
    out = np.zeros_like(masks, dtype=bool)
    for i in order:
        m = masks[i].astype(bool) & ~taken
        out[i] = m
        taken |= m
    return out


def overlapping_pair(rles: list[dict], boxes: np.ndarray | None = None) -> tuple[int, int] | None:
    """(i, j), i < j, of two masks sharing a pixel (the pair with the largest IoU), or None.

    Boxes (x0, y0, x1, y1; computed if None) prune the pairs first; only masks whose boxes
    meet another box go to pycocotools' pairwise IoU.
    """
    n = len(rles)
    if n < 2:
        return None
    b = rle_boxes(rles) if boxes is None else np.asarray(boxes)
    ov = ((b[:, None, 0] < b[None, :, 2]) & (b[None, :, 0] < b[:, None, 2])
          & (b[:, None, 1] < b[None, :, 3]) & (b[None, :, 1] < b[:, None, 3]))
    np.fill_diagonal(ov, False)
    if not ov.any():
        return None
    idx = np.flatnonzero(ov.any(1))
    sub = [rles[i] for i in idx]
    o = np.asarray(mask_utils.iou(sub, sub, [False] * len(sub)), dtype=np.float64).reshape(len(sub), len(sub))
    np.fill_diagonal(o, 0)
    if not (o > 0).any():
        return None
    i, j = np.unravel_index(np.argmax(o), o.shape)
    return tuple(sorted((int(idx[i]), int(idx[j]))))


def rle_centres(rles: list[dict]) -> np.ndarray:
    """Centres of mass (x, y) of RLE masks without decoding them (what mask_centres gives
    for the decoded masks), (N, 2) float32; NaN for empty. Runs are column-major (pixel
    index i = x * h + y); the sums of x and y over a run [a, b) come in closed form."""
    from motskit.data.rle_check import rle_runs

    n = len(rles)
    if n == 0:
        return np.zeros((0, 2), dtype=np.float32)
    h = int(rles[0]["size"][0])
    counts = [r["counts"].decode("ascii") if isinstance(r["counts"], bytes) else r["counts"] for r in rles]
    runs, owner = rle_runs(counts)
    runs = runs.astype(np.float64)
    # start of every run within its own string (cumsum restarted per string)
    ends = np.cumsum(runs)
    first = np.r_[True, owner[1:] != owner[:-1]]
    base = np.maximum.accumulate(np.where(first, ends - runs, 0.0))
    start = ends - runs - base
    stop = start + runs
    # runs alternate background / foreground, starting with background, per string
    k = np.arange(len(runs)) - np.maximum.accumulate(np.where(first, np.arange(len(runs)), 0))
    fg = (k % 2) == 1

    def sx(m):  # sum of floor(i / h) for i < m
        q, r = np.floor_divide(m, h), np.mod(m, h)
        return h * q * (q - 1) / 2 + r * q

    def sy(m):  # sum of i mod h for i < m
        q, r = np.floor_divide(m, h), np.mod(m, h)
        return q * h * (h - 1) / 2 + r * (r - 1) / 2

    a, b, o = start[fg], stop[fg], owner[fg]
    area = np.bincount(o, weights=b - a, minlength=n)
    xs = np.bincount(o, weights=sx(b) - sx(a), minlength=n)
    ys = np.bincount(o, weights=sy(b) - sy(a), minlength=n)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.stack([xs / area, ys / area], axis=1).astype(np.float32)
