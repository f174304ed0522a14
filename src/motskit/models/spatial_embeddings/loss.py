"""Spatial Embeddings' training loss and its targets (shared/spec/spatial_embeddings.md §3).

Per image and GT instance k (mask M_k, class c_k): centre C_k = mean grid coordinate over
M_k, sigma_k = mean sigma over M_k, phi_k = exp(-sum_axis exp(10 sigma_k) (e - C_k)^2);
instance loss = Lovasz hinge of 2 phi_k - 1 against M_k; variance loss = mean over M_k of
(sigma - sigma_k.detach())^2; seed loss (channel c_k) = foreground_weight * sum over M_k of
(seed - phi_k.detach())^2, plus, per class channel, sum of seed^2 over its background
pixels (x ignore_weight over ignore regions), all / (H W). Instance and variance losses are
averaged over the image's instances; total = w_inst * inst + w_var * var + w_seed * seed,
averaged over the batch.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from motskit.models.spatial_embeddings.cluster import coordinate_grid


@dataclass
class SELossConfig:
    """PointTrack's car fine-tuning weights."""

    w_inst: float = field(default=1.0, metadata={"bounds": (0.0, None)})
    w_var: float = field(default=10.0, metadata={"bounds": (0.0, None)})
    w_seed: float = field(default=1.0, metadata={"bounds": (0.0, None)})
    foreground_weight: float = field(default=200.0, metadata={"bounds": (0.0, None)})
    ignore_weight: float = field(default=10.0, metadata={"bounds": (0.0, None)})


@dataclass
class SETarget:
    """One image: masks (K, H, W) bool, labels (K,) class channel index, ignore (H, W) bool."""

    masks: torch.Tensor
    labels: torch.Tensor
    ignore: torch.Tensor | None = None

    def to(self, device) -> "SETarget":
        return SETarget(self.masks.to(device), self.labels.to(device),
                        None if self.ignore is None else self.ignore.to(device))


def make_target(masks, classes, class_ids: tuple[int, ...], ignore=None, device="cpu") -> SETarget:
    """Instance bitmaps (K, H, W) with KITTI class ids (K,) -> SETarget for a model whose
    seed channels are `class_ids` (instances of other classes are dropped)."""
    masks = torch.as_tensor(np.asarray(masks, dtype=bool), device=device)
    classes = np.asarray(classes).reshape(-1)
    lut = {int(c): i for i, c in enumerate(class_ids)}
    keep = [i for i, c in enumerate(classes) if int(c) in lut]
    labels = torch.as_tensor([lut[int(classes[i])] for i in keep], dtype=torch.int64, device=device)
    if masks.dim() != 3:
        masks = masks.reshape((0, *masks.shape[-2:]))
    masks = masks[keep] if keep else masks[:0]
    ign = None if ignore is None else torch.as_tensor(np.asarray(ignore, dtype=bool), device=device)
    return SETarget(masks, labels, ign)


def lovasz_grad(gt_sorted: torch.Tensor) -> torch.Tensor:
    """Gradient of the Lovasz extension of the Jaccard loss w.r.t. sorted errors
    (Berman et al. 2018): the Jaccard index differences along the sorted order."""
    gts = gt_sorted.sum()
    inter = gts - gt_sorted.cumsum(0)
    union = gts + (1 - gt_sorted).cumsum(0)
    jac = 1.0 - inter / union
    if len(gt_sorted) > 1:
        jac[1:] = jac[1:] - jac[:-1]
    return jac


def lovasz_hinge(logits: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
    """Binary Lovasz hinge of flat logits (P,) against 0 / 1 labels (P,)."""
    if logits.numel() == 0:
        return logits.sum() * 0.0
    signs = 2.0 * labels.float() - 1.0
    errors = 1.0 - logits * signs
    errors_sorted, perm = torch.sort(errors, descending=True)
    grad = lovasz_grad(labels.float()[perm])
    return torch.dot(torch.relu(errors_sorted), grad)


def se_loss(prediction: torch.Tensor, targets: list[SETarget], n_sigma: int = 2,
            cfg: SELossConfig | None = None, parts: bool = False):
    """prediction (B, 2 + n_sigma + classes, H, W) raw network output; one SETarget per
    image. Returns the scalar loss (and, with parts=True, a dict of the batch means of the
    instance, variance and seed terms)."""
    cfg = cfg or SELossConfig()
    b, ch, h, w = prediction.shape
    n_cls = ch - 2 - n_sigma
    grid = coordinate_grid(h, w, prediction.device)
    total = prediction.new_zeros(())
    sums = {"instance": 0.0, "variance": 0.0, "seed": 0.0}
    for i in range(b):
        t = targets[i]
        emb = torch.tanh(prediction[i, 0:2]) + grid  # (2, H, W)
        sigma = prediction[i, 2:2 + n_sigma]  # (n_sigma, H, W)
        seed = torch.sigmoid(prediction[i, 2 + n_sigma:2 + n_sigma + n_cls])  # (classes, H, W)
        inst_loss = prediction.new_zeros(())
        var_loss = prediction.new_zeros(())
        seed_loss = prediction.new_zeros(())
        ignore = t.ignore if t.ignore is not None else torch.zeros((h, w), dtype=torch.bool, device=prediction.device)
        for c in range(n_cls):
            fg_c = t.masks[t.labels == c].any(0) if len(t.masks) else torch.zeros_like(ignore)
            bg = ~fg_c & ~ignore
            seed_loss = seed_loss + torch.sum(seed[c][bg] ** 2)
            seed_loss = seed_loss + cfg.ignore_weight * torch.sum(seed[c][ignore & ~fg_c] ** 2)
        k_count = 0
        for k in range(len(t.masks)):
            m = t.masks[k]
            if not bool(m.any()):
                continue
            k_count += 1
            centre = grid[:, m].mean(1).view(2, 1, 1)
            s_in = sigma[:, m]  # (n_sigma, |M|)
            s_k = s_in.mean(1).view(n_sigma, 1)
            var_loss = var_loss + torch.mean((s_in - s_k.detach()) ** 2)
            bw = torch.exp(s_k * 10).view(n_sigma, 1, 1)
            phi = torch.exp(-1 * torch.sum(bw * (emb - centre) ** 2, 0))  # (H, W)
            inst_loss = inst_loss + lovasz_hinge((phi * 2 - 1).reshape(-1), m.reshape(-1))
            c = int(t.labels[k])
            seed_loss = seed_loss + cfg.foreground_weight * torch.sum((seed[c][m] - phi[m].detach()) ** 2)
        if k_count:
            inst_loss = inst_loss / k_count
            var_loss = var_loss / k_count
        seed_loss = seed_loss / (h * w)
        total = total + cfg.w_inst * inst_loss + cfg.w_var * var_loss + cfg.w_seed * seed_loss
        sums["instance"] += float(inst_loss.detach()) / b
        sums["variance"] += float(var_loss.detach()) / b
        sums["seed"] += float(seed_loss.detach()) / b
    loss = total / b
    return (loss, sums) if parts else loss
