"""Batch-hard triplet loss and the sampling of its batches (spec §3).

Batch: `tracks` random tracks; for each, a middle appearance m and the appearances at
m - g and m + g along the track's list of appearances (g ~ U{1..max_gap}, clipped to the
list), i.e. 3 crops per track. Loss: for each anchor, the hardest (farthest) positive and
the hardest (closest) negative by Euclidean distance, max(0, d_pos - d_neg + margin)
(PyTorch's MarginRankingLoss with target 1), averaged over anchors.
"""

from __future__ import annotations

import numpy as np
import torch


def pairwise_distances(x: torch.Tensor, eps: float = 1e-12) -> torch.Tensor:
    """(B, D) -> (B, B) Euclidean distances (gradient-safe at zero)."""
    d2 = (x[:, None, :] - x[None, :, :]).pow(2).sum(-1)
    return torch.sqrt(d2.clamp(min=eps)) * (d2 > eps)


def batch_hard_triplet(emb: torch.Tensor, labels: torch.Tensor, margin: float = 0.2,
                       groups: torch.Tensor | None = None) -> tuple[torch.Tensor, dict]:
    """emb (B, D), labels (B,) track labels; groups (B,) optional: negatives only within
    the same group (e.g. class). Anchors without a positive or a negative are skipped.
    Returns (loss, stats) with stats: fraction of active triplets, mean d_pos, d_neg."""
    d = pairwise_distances(emb)
    same = labels[:, None] == labels[None, :]
    eye = torch.eye(len(labels), dtype=torch.bool, device=emb.device)
    pos = same & ~eye
    neg = ~same
    if groups is not None:
        neg = neg & (groups[:, None] == groups[None, :])
    d_pos = torch.where(pos, d, torch.zeros_like(d)).amax(1)
    big = d.detach().max() + 1.0
    d_neg = torch.where(neg, d, big).amin(1)
    ok = pos.any(1) & neg.any(1)
    if not ok.any():
        z = emb.sum() * 0.0
        return z, {"active": 0.0, "d_pos": 0.0, "d_neg": 0.0}
    per = torch.relu(d_pos[ok] - d_neg[ok] + margin)
    with torch.no_grad():
        stats = {"active": float((per > 0).float().mean()), "d_pos": float(d_pos[ok].mean()),
                 "d_neg": float(d_neg[ok].mean())}
    return per.mean(), stats


def sample_triplet_batch(track_lengths: list[int], tracks: int, max_gap: int, rng: np.random.Generator
                         ) -> list[tuple[int, int]]:
    """-> [(track index, appearance index)] of 3 crops for each of `tracks` random tracks
    (without replacement when there are enough). Tracks of length 1 give 3 copies."""
    n = len(track_lengths)
    if n == 0:
        return []
    chosen = rng.choice(n, size=tracks, replace=n < tracks)
    out = []
    for t in chosen:
        length = int(track_lengths[t])
        m = int(rng.integers(0, length))
        g = int(rng.integers(1, max_gap + 1))
        for a in (m - g, m, m + g):
            out.append((int(t), min(max(a, 0), length - 1)))
    return out
