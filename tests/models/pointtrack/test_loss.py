"""Batch-hard triplet loss against a brute-force loop; triplet batch sampling (spec §3)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from motskit.models.pointtrack.loss import batch_hard_triplet, sample_triplet_batch


def brute_force(emb, labels, margin, groups=None):
    x = emb.numpy().astype(np.float64)
    n = len(x)
    losses = []
    for a in range(n):
        dp = [np.linalg.norm(x[a] - x[p]) for p in range(n) if p != a and labels[p] == labels[a]]
        dn = [np.linalg.norm(x[a] - x[q]) for q in range(n)
              if labels[q] != labels[a] and (groups is None or groups[q] == groups[a])]
        if dp and dn:
            losses.append(max(0.0, max(dp) - min(dn) + margin))
    return float(np.mean(losses))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_batch_hard_matches_brute_force(seed):
    g = torch.Generator().manual_seed(seed)
    emb = torch.randn(18, 4, generator=g) * 0.3
    labels = torch.arange(6).repeat_interleave(3)
    groups = torch.tensor([1] * 9 + [2] * 9)
    loss, st = batch_hard_triplet(emb, labels, 0.2)
    assert loss.item() == pytest.approx(brute_force(emb, labels, 0.2), rel=1e-5)
    loss_g, _ = batch_hard_triplet(emb, labels, 0.2, groups=groups)
    assert loss_g.item() == pytest.approx(brute_force(emb, labels, 0.2, groups), rel=1e-5)
    assert 0 <= st["active"] <= 1


def test_separated_clusters_have_zero_loss_and_gradients_are_finite():
    emb = torch.tensor([[0.0, 0], [0.0, 0.05], [5.0, 5], [5.0, 5.05]], requires_grad=True)
    loss, st = batch_hard_triplet(emb, torch.tensor([0, 0, 1, 1]), 0.2)
    assert loss.item() == 0.0 and st["active"] == 0.0
    emb2 = torch.zeros(4, 3, requires_grad=True)  # all identical: distance 0 everywhere
    loss2, _ = batch_hard_triplet(emb2, torch.tensor([0, 0, 1, 1]), 0.2)
    assert loss2.item() == pytest.approx(0.2)
    loss2.backward()
    assert torch.isfinite(emb2.grad).all()


def test_sampler_three_crops_per_track_with_gap():
    rng = np.random.default_rng(0)
    lengths = [50, 3, 1, 30] + [20] * 30
    for _ in range(20):
        batch = sample_triplet_batch(lengths, 24, 10, rng)
        assert len(batch) == 72
        tracks = [t for t, _ in batch[::3]]
        assert len(set(tracks)) == 24  # without replacement when enough tracks
        for k in range(24):
            (t0, a), (t1, m), (t2, b) = batch[3 * k:3 * k + 3]
            assert t0 == t1 == t2
            n = lengths[t0]
            assert 0 <= a <= m <= b < n
            # the gap is the same on both sides unless clipped, and at most 10
            assert m - a <= 10 and b - m <= 10
            if a > 0 and b < n - 1:
                assert m - a == b - m >= 1
    few = sample_triplet_batch([5, 5], 24, 10, rng)
    assert len(few) == 72  # with replacement when there are fewer tracks than asked
