"""Matrix NMS (SOLOv2): decay every mask's score by its overlap with higher-scored masks of
the same class, all pairs at once (one matrix product, no loop over masks).

For masks sorted by descending score, IoU_ij (i < j, same class) is the upper triangle of
the IoU matrix; compensate_i = max_k IoU_ki is mask i's own largest overlap with a better
mask; decay_j = min_i f(IoU_ij) / f(compensate_i), with f(x) = exp(-sigma x^2) (gaussian)
or 1 - x (linear).
"""

from __future__ import annotations

import torch


def _same_label_intersections(flat: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
    """(N, N) pixel intersections of binary masks (N, HW) float, computed only between masks of
    the same label (one product per label; the other entries are 0, and the decay ignores them
    anyway). Counts of 0/1 products are integers below 2**24, exact in float32 whatever the
    summation order, so this equals `flat @ flat.T` on every same-label pair."""
    n = flat.shape[0]
    uniq = torch.unique(labels)
    if uniq.numel() <= 1:
        return flat @ flat.T
    inter = flat.new_zeros((n, n))
    for lab in uniq:
        g = torch.nonzero(labels == lab, as_tuple=True)[0]
        fg = flat[g]
        inter[g[:, None], g[None, :]] = fg @ fg.T
    return inter


def matrix_nms_decay(masks: torch.Tensor, labels: torch.Tensor, areas: torch.Tensor | None = None,
                     kernel: str = "gaussian", sigma: float = 2.0) -> torch.Tensor:
    """Decay factors in (0, 1] for N masks already sorted by descending score.

    masks: (N, H, W) bool/float binary masks; labels: (N,) int; areas: (N,) mask areas
    (computed when None). Returns (N,) float32.
    """
    n = masks.shape[0]
    if n == 0:
        return masks.new_zeros(0, dtype=torch.float32)
    flat = masks.reshape(n, -1).float()
    if areas is None:
        areas = flat.sum(1)
    areas = areas.float()
    inter = _same_label_intersections(flat, labels)
    union = areas[:, None] + areas[None, :] - inter
    iou = (inter / union.clamp(min=1e-6)).triu(diagonal=1)
    same = (labels[:, None] == labels[None, :]).triu(diagonal=1)
    iou = iou * same
    comp = iou.max(0).values[:, None]          # (N, 1): row i holds compensate_i
    if kernel == "gaussian":
        ratio = torch.exp(-sigma * (iou**2 - comp**2))
    elif kernel == "linear":
        ratio = (1 - iou) / (1 - comp).clamp(min=1e-6)
    else:
        raise ValueError(f"unknown Matrix NMS kernel {kernel!r}; use 'gaussian' or 'linear'")
    return ratio.min(0).values


def mask_matrix_nms(masks: torch.Tensor, labels: torch.Tensor, scores: torch.Tensor,
                    areas: torch.Tensor | None = None, nms_pre: int = 500, max_num: int = 100,
                    kernel: str = "gaussian", sigma: float = 2.0, update_thr: float = 0.05):
    """Sort, keep the top `nms_pre`, decay by Matrix NMS, keep scores >= update_thr, then
    the top `max_num`. Returns (scores, labels, keep_idx) with keep_idx into the inputs,
    in descending order of the decayed score."""
    order = torch.argsort(scores, descending=True, stable=True)
    if nms_pre > 0:
        order = order[:nms_pre]
    s = scores[order]
    lab = labels[order]
    decay = matrix_nms_decay(masks[order], lab, None if areas is None else areas[order], kernel, sigma)
    s = s * decay
    keep = s >= update_thr
    order, s, lab = order[keep], s[keep], lab[keep]
    top = torch.argsort(s, descending=True, stable=True)
    if max_num > 0:
        top = top[:max_num]
    return s[top], lab[top], order[top]
