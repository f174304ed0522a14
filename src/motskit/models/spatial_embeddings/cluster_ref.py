"""The straightforward greedy clustering of Spatial Embeddings (spec §2), one candidate
seed at a time with a host sync per candidate, as the reference implementation loops.

Kept as the ground truth for `cluster.cluster` (the tests compare both on the same maps)
and as the baseline of benchmarks/clustering.py. Same inputs and outputs as `cluster`.
"""

from __future__ import annotations

import torch

from motskit.models.spatial_embeddings.cluster import coordinate_grid, relabel


@torch.no_grad()
def cluster_reference(prediction: torch.Tensor, n_sigma: int = 2, threshold: float = 0.94,
                      min_pixel: int = 160, seed_channel: int = 0, stats: dict | None = None
                      ) -> tuple[torch.Tensor, torch.Tensor]:
    """(2 + n_sigma + classes, H, W) raw map -> (instance map (H, W) int64, 0 = none, ids
    1..n; scores (n,) float32), for the seed channel `seed_channel`. stats: if given, gets
    "foreground" (pixels) and "seeds" (candidate seeds visited)."""
    _, h, w = prediction.shape
    dev = prediction.device
    prediction = prediction.to(torch.float32)
    emb = torch.tanh(prediction[0:2]) + coordinate_grid(h, w, dev)
    sigma = prediction[2:2 + n_sigma]
    seed = torch.sigmoid(prediction[2 + n_sigma + seed_channel:2 + n_sigma + seed_channel + 1])
    instance_map = torch.zeros((h, w), dtype=torch.int64, device=dev)
    mask = seed > 0.5
    scores: list[float] = []
    if stats is not None:
        stats.update(foreground=int(mask.sum().item()), seeds=0)
    if mask.sum().item() <= min_pixel:
        return instance_map, torch.zeros(0)
    emb_m = emb[mask.expand_as(emb)].view(2, -1)
    sigma_m = sigma[mask.expand_as(sigma)].view(n_sigma, -1)
    seed_m = seed[mask].view(1, -1)
    unclustered = torch.ones(mask.sum().item(), dtype=torch.bool, device=dev)
    inst_m = torch.zeros(mask.sum().item(), dtype=torch.int64, device=dev)
    count = 1
    while unclustered.sum().item() > min_pixel:
        i = (seed_m * unclustered.to(seed_m.dtype)).argmax().item()
        value = (seed_m[0, i]).item()
        if value < threshold:
            break
        if stats is not None:
            stats["seeds"] += 1
        centre = emb_m[:, i:i + 1]
        unclustered[i] = False
        s = torch.exp(sigma_m[:, i:i + 1] * 10)
        dist = torch.exp(-1 * torch.sum(torch.pow(emb_m - centre, 2) * s, 0))
        proposal = dist > 0.5
        n = proposal.sum().item()
        if n > min_pixel and unclustered[proposal].sum().item() * 2 > n:
            inst_m[proposal] = count
            scores.append(value)
            count += 1
        unclustered[proposal] = False
    instance_map[mask[0]] = inst_m
    return relabel(instance_map, torch.tensor(scores, dtype=torch.float32))
