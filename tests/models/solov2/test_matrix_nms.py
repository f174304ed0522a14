"""Matrix NMS against a naive per-mask numpy reference written from the paper's definition."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from motskit.models.solov2.matrix_nms import mask_matrix_nms, matrix_nms_decay


def naive_decay(masks: np.ndarray, labels: np.ndarray, kernel: str, sigma: float) -> np.ndarray:
    """decay_j = min(1, min_{i<j, same class} f(IoU_ij) / f(comp_i)), comp_i = max_{k<i, same
    class} IoU_ki; masks sorted by descending score."""
    n = len(masks)
    f = (lambda x: math.exp(-sigma * x * x)) if kernel == "gaussian" else (lambda x: 1.0 - x)

    def iou(a, b):
        inter = np.logical_and(masks[a], masks[b]).sum()
        union = np.logical_or(masks[a], masks[b]).sum()
        return inter / union if union else 0.0

    comp = [max([iou(k, i) for k in range(i) if labels[k] == labels[i]], default=0.0) for i in range(n)]
    out = np.ones(n)
    with np.errstate(divide="ignore", invalid="ignore"):  # comp_i = 1 (linear): never the min
        _fill(out, n, labels, iou, f, comp)
    return out


def _fill(out, n, labels, iou, f, comp):
    for j in range(n):
        for i in range(j):
            if labels[i] == labels[j]:
                out[j] = min(out[j], np.float64(f(iou(i, j))) / np.float64(f(comp[i])))


def random_masks(rng, n, h=12, w=14):
    """Overlapping random rectangles (plus noise) so IoUs cover 0..1."""
    masks = np.zeros((n, h, w), bool)
    for k in range(n):
        y0, x0 = rng.integers(0, h - 3), rng.integers(0, w - 3)
        masks[k, y0:y0 + rng.integers(2, h - y0 + 1), x0:x0 + rng.integers(2, w - x0 + 1)] = True
        masks[k] ^= rng.random((h, w)) < 0.05
        masks[k, y0, x0] = True
    return masks


@pytest.mark.parametrize("kernel", ["gaussian", "linear"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_decay_matches_naive(kernel, seed):
    rng = np.random.default_rng(seed)
    n = 30
    masks = random_masks(rng, n)
    masks[5] = masks[3]          # an exact duplicate (IoU 1 with a better mask)
    labels = rng.integers(0, 3, n)
    labels[5] = labels[3]
    got = matrix_nms_decay(torch.from_numpy(masks), torch.from_numpy(labels), kernel=kernel, sigma=2.0)
    want = naive_decay(masks, labels, kernel, 2.0)
    np.testing.assert_allclose(got.numpy(), want, rtol=1e-5, atol=1e-6)
    if kernel == "linear" and labels[5] == labels[3]:
        assert got[5] == pytest.approx(0.0, abs=1e-6)


def test_decay_hand_computed():
    """Two masks of 4 and 2 pixels, IoU 0.5: decay of the second = exp(-2 * 0.25)."""
    m = torch.zeros(3, 2, 4, dtype=torch.bool)
    m[0, 0, :4] = True
    m[1, 0, :2] = True
    m[2, 1, :] = True            # disjoint third mask, same class
    d = matrix_nms_decay(m, torch.tensor([0, 0, 0]), kernel="gaussian", sigma=2.0)
    np.testing.assert_allclose(d.numpy(), [1.0, math.exp(-0.5), 1.0], rtol=1e-6)
    d = matrix_nms_decay(m, torch.tensor([0, 1, 0]), kernel="linear")
    np.testing.assert_allclose(d.numpy(), [1.0, 1.0, 1.0])
    assert matrix_nms_decay(m[:0], torch.zeros(0)).shape == (0,)


def naive_mask_matrix_nms(masks, labels, scores, nms_pre, max_num, kernel, sigma, thr):
    order = sorted(range(len(scores)), key=lambda i: (-scores[i], i))[:nms_pre]
    dec = naive_decay(masks[order], labels[order], kernel, sigma)
    s = scores[order] * dec
    kept = [(s[k], order[k], labels[order[k]]) for k in range(len(order)) if s[k] >= thr]
    kept.sort(key=lambda t: -t[0])
    kept = kept[:max_num]
    return (np.array([t[0] for t in kept]), np.array([t[2] for t in kept]), np.array([t[1] for t in kept]))


@pytest.mark.parametrize("kernel", ["gaussian", "linear"])
def test_full_pipeline_matches_naive(kernel):
    rng = np.random.default_rng(7)
    n = 60
    masks = random_masks(rng, n)
    labels = rng.integers(0, 2, n)
    scores = rng.random(n).astype(np.float32)
    s, lab, idx = mask_matrix_nms(torch.from_numpy(masks), torch.from_numpy(labels), torch.from_numpy(scores),
                                  nms_pre=40, max_num=15, kernel=kernel, sigma=2.0, update_thr=0.05)
    ws, wl, wi = naive_mask_matrix_nms(masks, labels, scores, 40, 15, kernel, 2.0, 0.05)
    assert len(s) == len(ws) <= 15
    np.testing.assert_array_equal(idx.numpy(), wi)
    np.testing.assert_array_equal(lab.numpy(), wl)
    np.testing.assert_allclose(s.numpy(), ws, rtol=1e-5)
    assert (s.numpy() >= 0.05).all()
