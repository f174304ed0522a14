"""PointTrack-exact point clouds (shared/spec/pointtrack.md §1), for embedders converted
from PointTrack's published weights (`PointCloudConfig.layout == "pointtrack"`), so that
they see the inputs they were trained on. One object at a time, on the given device.

Per object (mask pixels in row-major order):
- tight box rows v0 .. v1 and columns u0 .. u1 (exclusive ends); the crop grows it by
  int(grow * (v1 - v0)) rows and int(grow * (u1 - u0)) columns per side, clipped: the start
  to 0, the exclusive end to H - 1 and W - 1 (the last row and column never enter a crop);
- centre: mean row and column of the mask pixels inside the crop;
- foreground: n_fg of those pixels, uniform with replacement: B, G, R (/ 255), (row - cy,
  col - cx) / offset_scale;
- environment: n_env of the crop's other pixels, uniform with replacement: colour, offsets,
  then PointTrack's fixed category code of the pixel (another instance of the same class:
  code 2, anything else, including other classes and ignore regions: code 0); all zeros
  when the crop has no such pixel;
- box code: the tight box with inclusive ends (x0, y0, x1 = max column, y1 = max row)
  divided by 1242 x 375, as (cx, cy, w + 1, h + 1) x 100, times 1 / 1000^(k / freqs),
  sin then cos (value-major, as `pointcloud.box_code`).

Samples can be injected as ranks into the foreground / environment pixel lists of the
crop (row-major), which samples nothing (what the tests compare against hand-made frames).
"""

from __future__ import annotations

import numpy as np
import torch

from motskit.models.pointtrack.config import KITTI_SIZE, POINTTRACK_CATEGORY_CODES, PointCloudConfig


def box_code_pointtrack(box_incl, cfg: PointCloudConfig) -> np.ndarray:
    """(x0, y0, x1, y1) inclusive -> (4 * freqs * 2,) float32 code (normaliser 1242 x 375)."""
    h, w = KITTI_SIZE
    x0, y0, x1, y1 = (float(v) for v in box_incl)
    x0, x1, y0, y1 = x0 / w, x1 / w, y0 / h, y1 / h
    v = np.array([(x0 + x1) / 2, (y0 + y1) / 2, x1 - x0 + 1, y1 - y0 + 1]) * 100.0
    freq = 1.0 / (1000.0 ** (np.arange(cfg.box_freqs) / cfg.box_freqs))
    a = (v[:, None] * freq[None, :]).reshape(-1)
    return np.concatenate([np.sin(a), np.cos(a)]).astype(np.float32)


def crop_of(mask_rows, mask_cols, h: int, w: int, grow: float):
    """Tight box (exclusive) -> the clipped crop (r0, r1, c0, c1), exclusive ends <= h-1, w-1."""
    v0, v1 = int(mask_rows.min()), int(mask_rows.max()) + 1
    u0, u1 = int(mask_cols.min()), int(mask_cols.max()) + 1
    gy, gx = int(grow * (v1 - v0)), int(grow * (u1 - u0))
    return max(v0 - gy, 0), min(v1 + gy, h - 1), max(u0 - gx, 0), min(u1 + gx, w - 1)


def pointtrack_point_clouds(image, masks, classes, cfg: PointCloudConfig, generator: torch.Generator | None = None,
                            select=None, fg_idx=None, env_idx=None):
    """image (H, W, 3) BGR (uint8 or 0..255 float) tensor, masks (M, H, W) bool tensor (or
    an RLEMasks), classes (M,) -> PointClouds of the objects `select` (default all).
    fg_idx / env_idx: optional (K, n) ranks into each object's crop pixel lists."""
    from motskit.models.pointtrack.pointcloud import PointClouds, RLEMasks

    if isinstance(masks, RLEMasks):
        from pycocotools import mask as mask_utils

        bm = mask_utils.decode(masks.rles) if masks.rles else np.zeros((*masks.shape[1:], 0), np.uint8)
        masks = torch.from_numpy(np.ascontiguousarray(bm.transpose(2, 0, 1)).astype(bool)).to(masks.device)
    dev = masks.device
    m_all, H, W = masks.shape
    classes = torch.as_tensor(classes, device=dev).to(torch.int64).reshape(-1)
    sel = list(range(m_all)) if select is None else [int(v) for v in torch.as_tensor(select).reshape(-1).tolist()]
    img = image.to(dev).to(torch.float32) / 255.0
    codes = torch.tensor(POINTTRACK_CATEGORY_CODES, dtype=torch.float32, device=dev)
    nf, ne = cfg.n_fg, cfg.n_env
    k = len(sel)
    fg = torch.zeros((k, nf, 5), device=dev)
    env = torch.zeros((k, ne, 8), device=dev)
    box = torch.zeros((k, cfg.box_dim), device=dev)
    out_fi = torch.full((k, nf), -1, dtype=torch.int64, device=dev)
    out_ei = torch.full((k, ne), -1, dtype=torch.int64, device=dev)
    fpix = torch.zeros((k, nf), dtype=torch.int64, device=dev)
    epix = torch.zeros((k, ne), dtype=torch.int64, device=dev)
    fcnt = torch.zeros(k, dtype=torch.int64, device=dev)
    ecnt = torch.zeros(k, dtype=torch.int64, device=dev)
    boxes = torch.zeros((k, 4), dtype=torch.int64, device=dev)
    centres = torch.full((k, 2), float("nan"), dtype=torch.float64, device=dev)
    for r, i in enumerate(sel):
        ys, xs = masks[i].nonzero(as_tuple=True)
        if ys.numel() == 0:
            continue
        r0, r1, c0, c1 = crop_of(ys, xs, H, W, cfg.grow)
        boxes[r] = torch.tensor([int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1])
        box[r] = torch.from_numpy(box_code_pointtrack((int(xs.min()), int(ys.min()), int(xs.max()), int(ys.max())),
                                                      cfg)).to(dev)
        crop = masks[i, r0:r1, c0:c1]
        fy, fx = crop.nonzero(as_tuple=True)
        if fy.numel() == 0:  # the mask lies in the last row / column only
            continue
        cy = fy.to(torch.float64).mean() + r0
        cx = fx.to(torch.float64).mean() + c0
        centres[r] = torch.stack([cy, cx])
        fcnt[r] = fy.numel()
        fi = (torch.randint(0, fy.numel(), (nf,), generator=generator, device=dev) if fg_idx is None
              else torch.as_tensor(fg_idx[r], device=dev).to(torch.int64))
        py, px = fy[fi] + r0, fx[fi] + c0
        out_fi[r], fpix[r] = fi, py * W + px
        fg[r, :, 0:3] = img[py, px]
        fg[r, :, 3] = ((py - cy) / cfg.offset_scale).to(torch.float32)
        fg[r, :, 4] = ((px - cx) / cfg.offset_scale).to(torch.float32)
        ey, ex = (~crop).nonzero(as_tuple=True)
        ecnt[r] = ey.numel()
        if ey.numel() == 0:
            continue
        ei = (torch.randint(0, ey.numel(), (ne,), generator=generator, device=dev) if env_idx is None
              else torch.as_tensor(env_idx[r], device=dev).to(torch.int64))
        qy, qx = ey[ei] + r0, ex[ei] + c0
        out_ei[r], epix[r] = ei, qy * W + qx
        others = (classes == classes[i]).clone()
        others[i] = False
        same = masks[others][:, r0:r1, c0:c1].any(0) if bool(others.any()) else torch.zeros_like(crop)
        label = torch.where(same[qy - r0, qx - c0], 2, 0)
        env[r, :, 0:3] = img[qy, qx]
        env[r, :, 3] = ((qy - cy) / cfg.offset_scale).to(torch.float32)
        env[r, :, 4] = ((qx - cx) / cfg.offset_scale).to(torch.float32)
        env[r, :, 5:8] = codes[label]
    return PointClouds(fg, env, box, out_fi, out_ei, fcnt, ecnt, boxes, centres, fpix, epix)
