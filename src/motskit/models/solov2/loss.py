"""SOLOv2 losses (spec section 2): Dice on the masks of positive cells, sigmoid focal loss
on the category grids.

- Dice: 1 - 2 sum(p q) / (sum(p^2) + sum(q^2) + 0.002) per positive, averaged over the
  positives of the batch (all levels together), weight 3.
- Focal: gamma 2, alpha 0.25, summed over every cell, level and class, divided by
  num_pos + 1, weight 1.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn as nn

from motskit.models.solov2.targets import LevelTargets


def dice_loss(probs: torch.Tensor, targets: torch.Tensor, eps: float = 0.001) -> torch.Tensor:
    """(P, h, w) probabilities and targets -> (P,) Dice losses; eps is added to each sum."""
    p = probs.flatten(1).float()
    q = targets.flatten(1).float()
    inter = (p * q).sum(1)
    return 1.0 - 2.0 * inter / ((p * p).sum(1) + eps + (q * q).sum(1) + eps)


def sigmoid_focal_loss(logits: torch.Tensor, targets: torch.Tensor, gamma: float = 2.0,
                       alpha: float = 0.25) -> torch.Tensor:
    """Element-wise focal loss of logits against {0, 1} targets (same shape); not reduced."""
    logits = logits.float()
    targets = targets.float()
    p = torch.sigmoid(logits)
    ce = nn.functional.binary_cross_entropy_with_logits(logits, targets, reduction="none")
    p_t = p * targets + (1 - p) * (1 - targets)
    a_t = alpha * targets + (1 - alpha) * (1 - targets)
    return a_t * (1 - p_t) ** gamma * ce


@dataclass
class LossConfig:
    """Weights and focal parameters (spec defaults)."""

    mask_weight: float = 3.0
    cate_weight: float = 1.0
    focal_gamma: float = 2.0
    focal_alpha: float = 0.25


class SOLOv2Loss(nn.Module):
    """Loss of one batch from the network outputs and per-image targets.

    forward(cate_preds, kernel_preds, mask_feats, targets):
      cate_preds: per level (B, C, S, S) logits; kernel_preds: per level (B, E, S, S);
      mask_feats: (B, E, H/4, W/4); targets: per image, per level LevelTargets.
    Returns a dict with `loss` (to back-propagate), `loss_cate`, `loss_mask` and `num_pos`.
    """

    def __init__(self, config: LossConfig | None = None):
        super().__init__()
        self.config = config or LossConfig()

    def forward(self, cate_preds, kernel_preds, mask_feats, targets: list[list[LevelTargets]]):
        cfg = self.config
        num_classes = cate_preds[0].shape[1]
        mask_probs, mask_tgts = [], []
        cate_sum = mask_feats.new_zeros((), dtype=torch.float32)
        num_pos = 0
        for lvl, (cp, kp) in enumerate(zip(cate_preds, kernel_preds)):
            b, c, s, _ = cp.shape
            for i in range(b):
                t = targets[i][lvl]
                onehot = torch.zeros((s * s, num_classes + 1), device=cp.device, dtype=torch.float32)
                onehot.scatter_(1, t.cate.reshape(-1, 1), 1.0)
                logits = cp[i].reshape(c, s * s).t()
                cate_sum = cate_sum + sigmoid_focal_loss(
                    logits, onehot[:, :num_classes], cfg.focal_gamma, cfg.focal_alpha).sum()
                if len(t.pos):
                    kernels = kp[i].reshape(kp.shape[1], s * s)[:, t.pos].t()  # (P, E)
                    logits_m = torch.einsum("pe,ehw->phw", kernels.float(), mask_feats[i].float())
                    mask_probs.append(torch.sigmoid(logits_m))
                    mask_tgts.append(t.masks)
                    num_pos += len(t.pos)
        loss_cate = cate_sum / (num_pos + 1)
        if mask_probs:
            loss_mask = dice_loss(torch.cat(mask_probs), torch.cat(mask_tgts)).mean()
        else:  # keep the graph connected so every parameter gets a (zero) gradient
            loss_mask = mask_feats.sum() * 0.0 + sum(k.sum() for k in kernel_preds) * 0.0
        loss = cfg.cate_weight * loss_cate + cfg.mask_weight * loss_mask
        return {"loss": loss, "loss_cate": loss_cate.detach(), "loss_mask": loss_mask.detach(),
                "num_pos": num_pos}
