"""Numpy reference point clouds, one object at a time on the CPU (how PointTrack did it).

Same definitions as `pointcloud.build_point_clouds` (see there): the object's pixel
lists are its mask pixels and its grown-box-minus-mask pixels in row-major order, and the
sampled points are given as ranks into those lists (or drawn with `rng.integers`). Used by
the tests (identical features for the same ranks) and by benchmarks/pointcloud.py. Samples
can also be given as flat pixel positions y * W + x (what the batched builder returns); they
are turned into ranks by searching the object's own pixel lists.
"""

from __future__ import annotations

import numpy as np

from motskit.data.classes import IGNORE
from motskit.models.pointtrack.config import (
    CATEGORY_CODES,
    KITTI_SIZE,
    LABEL_IGNORE,
    LABEL_OTHER_CLASS,
    LABEL_SAME_CLASS,
    PointCloudConfig,
)

# label priorities 0 background < 1 ignore < 2 other class < 3 same class


def box_code_ref(box, image_size, cfg: PointCloudConfig) -> np.ndarray:
    h, w = KITTI_SIZE if cfg.box_norm == "kitti" else image_size
    x0, y0, x1, y1 = (np.float32(v) for v in box)
    x0, x1 = x0 / np.float32(w), x1 / np.float32(w)
    y0, y1 = y0 / np.float32(h), y1 / np.float32(h)
    v = np.array([(x0 + x1) / 2, (y0 + y1) / 2, x1 - x0 + 1, y1 - y0 + 1], dtype=np.float32) * np.float32(100)
    freq = (1.0 / (1000.0 ** (np.arange(cfg.box_freqs, dtype=np.float32) / cfg.box_freqs))).astype(np.float32)
    a = (v[:, None] * freq[None, :]).reshape(-1)
    return np.concatenate([np.sin(a), np.cos(a)]).astype(np.float32)


def class_cover(masks, classes) -> dict[int, np.ndarray]:
    """Per class, the (H, W) union of its masks: the frame-level label source (PointTrack
    reads the frame's instance map; unions keep overlapping masks exact)."""
    return {int(c): masks[np.asarray(classes) == c].any(axis=0) for c in np.unique(classes)}


def _ranks_of(lists_flat, pix, what):
    """Flat pixel positions -> ranks in a sorted flat pixel list (every position must be on it)."""
    pix = np.asarray(pix, dtype=np.int64)
    r = np.searchsorted(lists_flat, pix)
    if len(pix) and (len(lists_flat) == 0 or (r >= len(lists_flat)).any() or (lists_flat[np.minimum(r, len(lists_flat) - 1)] != pix).any()):
        raise ValueError(f"{what} pixels not in the object's {what} pixel list")
    return r


def point_cloud_ref(image, masks, classes, i, cfg: PointCloudConfig, fg_idx=None, env_idx=None, rng=None,
                    cover=None, fg_pix=None, env_pix=None):
    """Point cloud of object i of a frame -> dict(fg (n_fg, 5), env (n_env, 8), box (64,),
    fg_idx, env_idx, centre (row, col), box_xyxy).

    image: (H, W, 3) uint8 BGR; masks: (M, H, W) bool; classes: (M,) class ids;
    cover: `class_cover(masks, classes)` if already computed for the frame. fg_pix / env_pix:
    samples as flat pixel positions instead of ranks.
    """
    H, W = masks.shape[1:]
    mask = masks[i]
    ys, xs = np.nonzero(mask)
    fg = np.zeros((cfg.n_fg, 5), dtype=np.float32)
    env = np.zeros((cfg.n_env, 8), dtype=np.float32)
    if len(ys) == 0:
        z = np.zeros(cfg.n_fg, np.int64), np.zeros(cfg.n_env, np.int64)
        return dict(fg=fg, env=env, box=np.zeros(cfg.box_dim, np.float32), fg_idx=z[0], env_idx=z[1],
                    centre=np.array([np.nan, np.nan]), box_xyxy=np.zeros(4))
    y0, y1, x0, x1 = ys.min(), ys.max(), xs.min(), xs.max()
    cy, cx = ys.mean(), xs.mean()
    gy = int(cfg.grow * (y1 - y0 + 1))
    gx = int(cfg.grow * (x1 - x0 + 1))
    cy0, cy1 = max(y0 - gy, 0), min(y1 + gy, H - 1)
    cx0, cx1 = max(x0 - gx, 0), min(x1 + gx, W - 1)
    crop = mask[cy0:cy1 + 1, cx0:cx1 + 1]
    ey, ex = np.nonzero(~crop)
    ey, ex = ey + cy0, ex + cx0
    if fg_pix is not None:
        fg_idx = _ranks_of(ys * W + xs, fg_pix, "mask")
    if env_pix is not None and len(ey):
        env_idx = _ranks_of(ey * W + ex, env_pix, "environment")
    if rng is None:
        rng = np.random.default_rng()
    if fg_idx is None:
        fg_idx = rng.integers(0, len(ys), cfg.n_fg)
    if env_idx is None:
        env_idx = rng.integers(0, max(len(ey), 1), cfg.n_env)
    fg_idx = np.asarray(fg_idx, dtype=np.int64)
    env_idx = np.asarray(env_idx, dtype=np.int64)

    py, px = ys[fg_idx], xs[fg_idx]
    fg[:, :3] = image[py, px].astype(np.float32) / np.float32(255.0)
    fg[:, 3] = ((py - cy) / cfg.offset_scale).astype(np.float32)
    fg[:, 4] = ((px - cx) / cfg.offset_scale).astype(np.float32)

    if len(ey):
        if cover is None:
            cover = class_cover(masks, classes)
        c = int(classes[i])
        sl = (slice(cy0, cy1 + 1), slice(cx0, cx1 + 1))
        lab = np.zeros(crop.shape, dtype=np.int64)
        if cfg.class_aware:
            for cc, cov in cover.items():
                if cc == IGNORE and cc != c:
                    lab[cov[sl]] = np.maximum(lab[cov[sl]], 1)
            for cc, cov in cover.items():
                if cc != IGNORE and cc != c:
                    lab[cov[sl]] = np.maximum(lab[cov[sl]], 2)
        if c in cover:
            lab[cover[c][sl] & ~crop] = 3  # other instances of the same class
        code_of = np.array([0, LABEL_IGNORE, LABEL_OTHER_CLASS, LABEL_SAME_CLASS])
        qy, qx = ey[env_idx], ex[env_idx]
        env[:, :3] = image[qy, qx].astype(np.float32) / np.float32(255.0)
        env[:, 3] = ((qy - cy) / cfg.offset_scale).astype(np.float32)
        env[:, 4] = ((qx - cx) / cfg.offset_scale).astype(np.float32)
        env[:, 5:] = np.asarray(CATEGORY_CODES, dtype=np.float32)[code_of[lab[qy - cy0, qx - cx0]]]
    box = (x0, y0, x1 + 1, y1 + 1)
    return dict(fg=fg, env=env, box=box_code_ref(box, (H, W), cfg), fg_idx=fg_idx, env_idx=env_idx,
                centre=np.array([cy, cx]), box_xyxy=np.array(box, dtype=np.float64))


def point_clouds_ref(image, masks, classes, cfg: PointCloudConfig, fg_idx=None, env_idx=None, rng=None,
                     fg_pix=None, env_pix=None):
    """All objects of a frame, one after the other -> (fg (N, n_fg, 5), env (N, n_env, 8), box (N, 64))."""
    cover = class_cover(masks, classes) if len(masks) else {}

    def at(a, i):
        return None if a is None else a[i]

    out = [point_cloud_ref(image, masks, classes, i, cfg, at(fg_idx, i), at(env_idx, i), rng, cover,
                           at(fg_pix, i), at(env_pix, i))
           for i in range(len(masks))]
    if not out:
        return (np.zeros((0, cfg.n_fg, 5), np.float32), np.zeros((0, cfg.n_env, 8), np.float32),
                np.zeros((0, cfg.box_dim), np.float32))
    return (np.stack([o["fg"] for o in out]), np.stack([o["env"] for o in out]), np.stack([o["box"] for o in out]))
