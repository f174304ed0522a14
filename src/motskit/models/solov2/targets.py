"""SOLOv2 training targets: which grid cells of which level are positive for which object.

Per level (spec section 2):
- an object belongs to every level whose (inclusive, overlapping) scale range holds
  sqrt(w * h) of its tight box;
- its centre is the mask centre of mass; the centre region has half-extent
  sigma * (w / 2, h / 2), is converted to grid cells and clipped to the 3x3 cells around
  the centre cell, so at most 9 cells per level are positive;
- each positive cell gets the object's class and, as mask target, the GT mask rescaled by
  1 / mask_stride (the mask-feature resolution).

Objects are written largest first, so where two objects claim one cell the smaller one wins
(the larger has more cells elsewhere and more pixels to be found by).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F


@dataclass
class LevelTargets:
    """Targets of one image at one level.

    cate: (S, S) int64 class index per cell, `num_classes` for background.
    pos: (P,) int64 flat indices (row * S + col) of the positive cells, ascending.
    masks: (P, H / stride, W / stride) float32 mask target of each positive cell.
    """

    cate: torch.Tensor
    pos: torch.Tensor
    masks: torch.Tensor

    def to(self, device) -> "LevelTargets":
        return LevelTargets(self.cate.to(device), self.pos.to(device), self.masks.to(device))


def downsample_masks(masks: torch.Tensor, stride: int) -> torch.Tensor:
    """(N, H, W) bool -> (N, H / stride, W / stride) float32 in {0, 1}: a low-resolution
    pixel is on when at least half of its stride x stride block is on."""
    if masks.shape[0] == 0:
        h, w = masks.shape[1:]
        return torch.zeros((0, h // stride, w // stride), dtype=torch.float32, device=masks.device)
    frac = F.avg_pool2d(masks[:, None].float(), kernel_size=stride, stride=stride)[:, 0]  # no copy if float
    return (frac >= 0.5).float()


def centre_cells(cx: float, cy: float, half_w: float, half_h: float, height: int, width: int,
                 num_grid: int) -> tuple[int, int, int, int]:
    """Inclusive cell range (top, bottom, left, right) of an object's centre region on an
    S x S grid laid over an H x W image, clipped to the 3x3 cells around the centre cell."""
    s = num_grid

    def cell(v: float, size: int) -> int:
        return min(max(int(v / size * s), 0), s - 1)

    ch, cw = cell(cy, height), cell(cx, width)
    top = max(cell(cy - half_h, height), ch - 1)
    bottom = min(cell(cy + half_h, height), ch + 1)
    left = max(cell(cx - half_w, width), cw - 1)
    right = min(cell(cx + half_w, width), cw + 1)
    return top, bottom, left, right


def build_targets(
    masks: torch.Tensor,
    labels: torch.Tensor,
    grids: tuple[int, ...],
    scale_ranges: tuple[tuple[float, float], ...],
    num_classes: int,
    sigma: float = 0.2,
    mask_stride: int = 4,
) -> list[LevelTargets]:
    """Targets of one image.

    masks: (N, H, W) bool GT masks at the (padded) network input size; H and W divisible by
    mask_stride. labels: (N,) int64 class indices in [0, num_classes). Objects with an empty
    mask, or an empty mask at 1 / mask_stride, are skipped (nothing to learn from).
    """
    if len(grids) != len(scale_ranges):
        raise ValueError(f"{len(grids)} grids but {len(scale_ranges)} scale ranges")
    masks = masks.bool()
    labels = torch.as_tensor(labels, dtype=torch.int64, device=masks.device).reshape(-1)
    n, height, width = masks.shape
    if len(labels) != n:
        raise ValueError(f"{n} masks but {len(labels)} labels")
    if n and (labels.min() < 0 or labels.max() >= num_classes):
        raise ValueError(f"labels must be in [0, {num_classes}), got {labels.tolist()}")
    if height % mask_stride or width % mask_stride:
        raise ValueError(f"input size {height}x{width} not divisible by the mask stride {mask_stride}")
    dev = masks.device

    # Per-object geometry, vectorised over objects; then a handful of scalars per object.
    mf = masks.float()
    rsum, csum = mf.sum(2), mf.sum(1)          # (N, H), (N, W) pixel counts
    area = rsum.sum(1)
    rows, cols = rsum > 0, csum > 0
    ar_h = torch.arange(height, device=dev)
    ar_w = torch.arange(width, device=dev)
    big = height + width
    y0 = torch.where(rows, ar_h, big).amin(1) if n else area
    y1 = torch.where(rows, ar_h, -1).amax(1) if n else area
    x0 = torch.where(cols, ar_w, big).amin(1) if n else area
    x1 = torch.where(cols, ar_w, -1).amax(1) if n else area
    cy = (rsum.double() @ ar_h.double()) / area.clamp(min=1).double() if n else area.double()
    cx = (csum.double() @ ar_w.double()) / area.clamp(min=1).double() if n else area.double()
    small = downsample_masks(mf, mask_stride)
    ok = (area > 0) & (small.flatten(1).amax(1) > 0) if n else area > 0
    geo = [(i, float(x1[i] - x0[i] + 1), float(y1[i] - y0[i] + 1), float(cx[i]), float(cy[i]), float(area[i]))
           for i in torch.nonzero(ok)[:, 0].tolist()]
    geo.sort(key=lambda g: -g[5])  # largest first; smaller objects overwrite shared cells

    out = []
    for s, (lo, hi) in zip(grids, scale_ranges):
        cate = torch.full((s, s), num_classes, dtype=torch.int64)
        owner = torch.full((s * s,), -1, dtype=torch.int64)
        for i, bw, bh, cx, cy, _ in geo:
            scale = (bw * bh) ** 0.5
            if not (lo <= scale <= hi):
                continue
            top, bottom, left, right = centre_cells(
                cx, cy, sigma * bw / 2, sigma * bh / 2, height, width, s)
            cate[top:bottom + 1, left:right + 1] = int(labels[i])
            for rr in range(top, bottom + 1):
                owner[rr * s + left: rr * s + right + 1] = i
        pos = torch.nonzero(owner >= 0)[:, 0]
        out.append(LevelTargets(
            cate=cate.to(dev),
            pos=pos.to(dev),
            masks=small[owner[pos].to(dev)] if len(pos) else small.new_zeros((0, *small.shape[1:])),
        ))
    return out
