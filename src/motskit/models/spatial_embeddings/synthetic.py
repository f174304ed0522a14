"""Synthetic raw Spatial Embeddings maps, shaped like a trained model's output on a KITTI
frame (objects whose pixel embeddings point at their centre with some scatter, seed maps
peaking inside objects, noisy fringes), for tests and benchmarks/clustering.py. Not data:
no network made them."""

from __future__ import annotations

import numpy as np
import torch

from motskit.models.spatial_embeddings.cluster import coordinate_grid


def synthetic_prediction(h: int = 375, w: int = 1242, n_objects: int = 12, seed: int = 0, n_sigma: int = 2,
                         scatter: float = 0.15, noise: float = 0.3, clutter: int = 0) -> torch.Tensor:
    """(2 + n_sigma + 1, h, w) float32 raw map with `n_objects` elliptic objects (overlapping
    ones allowed). scatter: embedding spread relative to the object's radius in embedding
    units (larger: more pixels fall outside their proposal); noise: logit noise. clutter:
    small confident false-positive speckles (3-9 px across, seed ~0.98, each pixel embedding
    at the speckle's centre), drawn after the objects; each becomes a visited, rejected seed."""
    rng = np.random.default_rng(seed)
    grid = coordinate_grid(h, w).numpy().astype(np.float64)
    tgt = grid.copy()  # embedding target per pixel (background: itself)
    sig = np.full((n_sigma, h, w), -1.0)
    logit = np.full((h, w), -4.0) + rng.normal(0, noise, (h, w))
    yy, xx = np.mgrid[0:h, 0:w]
    order = rng.permutation(n_objects)
    for k in order:
        bh = int(rng.integers(h // 12, h // 2))
        bw = int(bh * rng.uniform(1.0, 2.5))
        cy, cx = int(rng.integers(bh // 2, h - bh // 2)), int(rng.integers(0, w))
        r = ((yy - cy) / (bh / 2)) ** 2 + ((xx - cx) / (bw / 2)) ** 2
        inside = r < 1
        if not inside.any():
            continue
        centre = np.array([cx * 2 / 2047, cy / 1023])
        radius = np.array([bw / 2 * 2 / 2047, bh / 2 / 1023])  # object half size in embedding units
        spread = radius * 0.3  # embeddings collapse towards the centre
        for a in range(2):
            tgt[a][inside] = centre[a] + rng.normal(0, scatter, inside.sum()) * spread[a] * (1 + r[inside])
        # bandwidth so that the proposal radius is ~ `spread`: exp(10 s) * spread^2 = ln 2
        s_val = np.log(np.log(2) / (spread ** 2)) / 10
        for a in range(n_sigma):
            sig[a][inside] = s_val[min(a, 1)] + rng.normal(0, 0.02, inside.sum())
        logit[inside] = 6.0 * (1 - r[inside]) - 0.5 + rng.normal(0, noise, inside.sum())
    for _ in range(clutter):
        r0 = int(rng.integers(1, 5))
        cy, cx = int(rng.integers(r0, h - r0)), int(rng.integers(r0, w - r0))
        sl = (slice(cy - r0, cy + r0 + 1), slice(cx - r0, cx + r0 + 1))
        size = (2 * r0 + 1, 2 * r0 + 1)
        centre = (cx * 2 / 2047, cy / 1023)
        for a in range(2):  # embeddings at the speckle's centre (1 px scatter): one small proposal
            tgt[a][sl] = centre[a] + rng.normal(0, 1 / 1023, size)
        sig[(slice(None),) + sl] = np.log(np.log(2) / (3 / 1023) ** 2) / 10
        logit[sl] = 4.0 + rng.normal(0, noise, size)
    off = np.arctanh(np.clip(tgt - grid, -0.999, 0.999))
    pred = np.concatenate([off, sig, logit[None]], 0).astype(np.float32)
    return torch.from_numpy(pred)
