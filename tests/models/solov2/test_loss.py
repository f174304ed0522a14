"""Losses against hand-computed values and a numpy reference."""

import numpy as np
import pytest
import torch

from motskit.models.solov2.loss import SOLOv2Loss, dice_loss, sigmoid_focal_loss
from motskit.models.solov2.targets import LevelTargets


def test_dice_by_hand():
    p = torch.tensor([[1.0, 0.0, 0.5, 0.5]])
    q = torch.tensor([[1.0, 0.0, 1.0, 0.0]])
    # sum pq = 1.5, sum p^2 = 1.5, sum q^2 = 2 -> 1 - 3 / 3.502
    assert dice_loss(p, q).item() == pytest.approx(1 - 3 / 3.502, abs=1e-6)
    assert dice_loss(q, q).item() == pytest.approx(1 - 4 / 4.002, abs=1e-6)


def np_focal(x, t, g=2.0, a=0.25):
    p = 1 / (1 + np.exp(-x))
    return np.where(t == 1, -a * (1 - p) ** g * np.log(p), -(1 - a) * p ** g * np.log(1 - p))


def test_focal_matches_numpy():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(50, 3)) * 3
    t = (rng.random((50, 3)) < 0.3).astype(np.float64)
    got = sigmoid_focal_loss(torch.tensor(x), torch.tensor(t)).numpy()
    np.testing.assert_allclose(got, np_focal(x, t), rtol=1e-5, atol=1e-7)
    # hand value: logit 0 on a positive: 0.25 * 0.25 * ln 2
    assert sigmoid_focal_loss(torch.zeros(1), torch.ones(1)).item() == pytest.approx(0.0625 * np.log(2), rel=1e-6)


def test_solov2_loss_total_by_numpy():
    rng = np.random.default_rng(1)
    c, e, s, h, w = 2, 3, 2, 4, 4
    cate = rng.normal(size=(1, c, s, s)).astype(np.float32)
    kern = rng.normal(size=(1, e, s, s)).astype(np.float32)
    feats = rng.normal(size=(1, e, h, w)).astype(np.float32)
    # cells 1 and 2 positive with class 1 and 0; cell 0 and 3 background (2)
    cate_t = np.array([[2, 1], [0, 2]])
    masks_t = (rng.random((2, h, w)) < 0.5).astype(np.float32)
    tg = [[LevelTargets(torch.tensor(cate_t), torch.tensor([1, 2]), torch.tensor(masks_t))]]
    out = SOLOv2Loss()([torch.tensor(cate)], [torch.tensor(kern)], torch.tensor(feats), tg)
    # numpy reference
    onehot = np.zeros((s * s, c))
    for k, lab in enumerate(cate_t.reshape(-1)):
        if lab < c:
            onehot[k, lab] = 1
    focal = np_focal(cate[0].reshape(c, -1).T.astype(np.float64), onehot).sum() / 3
    d = []
    for j, cell in enumerate([1, 2]):
        kv = kern[0].reshape(e, -1)[:, cell]
        p = 1 / (1 + np.exp(-np.tensordot(kv, feats[0], axes=(0, 0))))
        q = masks_t[j]
        d.append(1 - 2 * (p * q).sum() / ((p * p).sum() + (q * q).sum() + 0.002))
    assert out["num_pos"] == 2
    assert out["loss_cate"].item() == pytest.approx(focal, rel=1e-5)
    assert out["loss_mask"].item() == pytest.approx(np.mean(d), rel=1e-5)
    assert out["loss"].item() == pytest.approx(focal + 3 * np.mean(d), rel=1e-5)


def test_no_positives_keeps_graph():
    cate = torch.zeros((1, 2, 2, 2), requires_grad=True)
    kern = torch.zeros((1, 3, 2, 2), requires_grad=True)
    feats = torch.zeros((1, 3, 4, 4), requires_grad=True)
    tg = [[LevelTargets(torch.full((2, 2), 2), torch.zeros(0, dtype=torch.int64), torch.zeros((0, 4, 4)))]]
    out = SOLOv2Loss()([cate], [kern], feats, tg)
    out["loss"].backward()
    # all-background focal at logit 0: 8 elements * 0.75 * 0.25 * ln 2, / (0 + 1)
    assert out["loss"].item() == pytest.approx(8 * 0.75 * 0.25 * np.log(2), rel=1e-6)
    assert kern.grad is not None and feats.grad is not None
