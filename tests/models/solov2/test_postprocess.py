"""Post-processing on hand-crafted network outputs with independently known results."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch

from motskit.models.solov2 import SOLOv2Config
from motskit.models.solov2.postprocess import decode_single, points_nms, postprocess

S = (40, 36, 24, 16, 12)


def naive_points_nms(heat: np.ndarray) -> np.ndarray:
    """Cell (r, c) survives iff it is >= every cell of rows r-1..r, cols c-1..c."""
    out = np.zeros_like(heat)
    c, h, w = heat.shape
    for k in range(c):
        for r in range(h):
            for q in range(w):
                win = heat[k, max(r - 1, 0):r + 1, max(q - 1, 0):q + 1]
                out[k, r, q] = heat[k, r, q] if heat[k, r, q] >= win.max() else 0
    return out


def test_points_nms_matches_naive():
    rng = np.random.default_rng(0)
    heat = rng.random((3, 9, 7)).astype(np.float32)
    heat[0, 2:4, 2:4] = 0.9  # ties: all four equal cells survive
    got = points_nms(torch.from_numpy(heat)[None])[0].numpy()
    np.testing.assert_array_equal(got, naive_points_nms(heat))


def _outputs(num_classes=2):
    """E = 2 mask features at 1/4 of a 64x128 padded input (16x32):
    channel 0: a 7x13 rectangle (rows 4..10, cols 8..20), channel 1: a 2x2 square."""
    e = 2
    mf = torch.full((1, e, 16, 32), -8.0)
    mf[0, 0, 4:11, 8:21] = 8.0
    mf[0, 1, 2:4, 25:27] = 8.0
    cates = [torch.full((1, num_classes, s, s), -10.0) for s in S]
    kernels = [torch.zeros((1, e, s, s)) for s in S]
    return cates, kernels, mf


def _cell(cates, kernels, lvl, r, c, cls, logit, kernel):
    cates[lvl][0, cls, r, c] = logit
    kernels[lvl][0, :, r, c] = torch.tensor(kernel, dtype=torch.float32)


META = {"ori_shape": (128, 256), "img_shape": (56, 112), "pad_shape": (64, 128)}


def _resize1d(v: np.ndarray, n: int) -> np.ndarray:
    """Half-pixel linear resampling of a 1-D signal to length n (numpy reference)."""
    src = np.clip((np.arange(n) + 0.5) * len(v) / n - 0.5, 0, len(v) - 1)
    return np.interp(src, np.arange(len(v)), v)


def _expected_rect_mask():
    """Reference for the rectangle: the soft map is s_out + (s_in - s_out) * ry * rx with
    ry/rx 1-D indicators, and bilinear resizing keeps that separable form, so resample the
    indicators in 1-D (x4 to the padded size, crop to 56x112, resize to 128x256)."""
    ry = np.zeros(16); ry[4:11] = 1
    rx = np.zeros(32); rx[8:21] = 1
    ry = _resize1d(_resize1d(ry, 64)[:56], 128)
    rx = _resize1d(_resize1d(rx, 128)[:112], 256)
    s_in, s_out = 1 / (1 + math.exp(-8)), 1 / (1 + math.exp(8))
    return s_out + (s_in - s_out) * ry[:, None] * rx[None, :] > 0.5


def _cfg(**kw):
    return dataclasses.replace(SOLOv2Config(), kernel_channels=32, **kw)


def test_decode_hand_crafted():
    cates, kernels, mf = _outputs()
    sig = lambda x: 1 / (1 + math.exp(-x))  # noqa: E731
    _cell(cates, kernels, 3, 5, 7, 0, 2.0, [1, 0])    # car, the rectangle
    _cell(cates, kernels, 3, 5, 8, 0, 1.5, [1, 0])    # right neighbour: removed by points NMS
    _cell(cates, kernels, 0, 10, 10, 1, 1.0, [0, 1])  # 4-pixel mask at stride 8: area filter
    _cell(cates, kernels, 2, 3, 3, 0, 0.0, [1, 0])    # same mask, same class, IoU 1: decayed
    _cell(cates, kernels, 1, 0, 0, 1, -1.0, [1, 0])   # same mask, other class: not decayed
    _cell(cates, kernels, 4, 6, 6, 1, -2.5, [1, 0])   # score 0.076 <= 0.1: dropped
    masks, scores, labels = decode_single([c[0] for c in cates], [k[0] for k in kernels], mf[0], META, _cfg())
    m = sig(8.0)  # maskness: every pixel of the binary mask has soft value sigmoid(8)
    np.testing.assert_allclose(scores.numpy(), [sig(2.0) * m, sig(-1.0) * m, 0.5 * m * math.exp(-2.0)],
                               rtol=1e-5)
    np.testing.assert_array_equal(labels.numpy(), [1, 2, 1])
    assert masks.shape == (3, 128, 256)
    want = _expected_rect_mask()
    for k in range(3):
        np.testing.assert_array_equal(masks[k].numpy(), want)

    # linear kernel: IoU 1 -> decay 0 -> below update_thr
    _, scores, labels = decode_single([c[0] for c in cates], [k[0] for k in kernels], mf[0], META,
                                      _cfg(kernel="linear"))
    np.testing.assert_array_equal(labels.numpy(), [1, 2])
    # max_per_img
    _, scores, _ = decode_single([c[0] for c in cates], [k[0] for k in kernels], mf[0], META,
                                 _cfg(max_per_img=1))
    assert len(scores) == 1
    # min_score (tracking's threshold) keeps the two scores above sig(-1) * m = 0.269 only
    _, scores, labels = decode_single([c[0] for c in cates], [k[0] for k in kernels], mf[0], META,
                                      _cfg(), min_score=0.25)
    np.testing.assert_allclose(scores.numpy(), [sig(2.0) * m, sig(-1.0) * m], rtol=1e-5)
    np.testing.assert_array_equal(labels.numpy(), [1, 2])


def test_postprocess_disjoint_and_batch():
    cates, kernels, mf = _outputs()
    _cell(cates, kernels, 3, 5, 7, 0, 2.0, [1, 0])
    _cell(cates, kernels, 1, 0, 0, 1, -1.0, [1, 0])
    # second image: nothing above the score threshold
    cates2 = [torch.cat([c, torch.full_like(c, -10.0)]) for c in cates]
    kernels2 = [torch.cat([k, k]) for k in kernels]
    mf2 = torch.cat([mf, mf])
    dets = postprocess(cates2, kernels2, mf2, [META, dict(META, ori_shape=(30, 40))], _cfg())
    assert len(dets) == 2
    assert len(dets[0]) == 1 and dets[0].classes.tolist() == [1]   # the pedestrian copy lost every pixel
    np.testing.assert_array_equal(dets[0].get_bitmaps()[0], _expected_rect_mask())
    assert (dets[1].height, dets[1].width, len(dets[1])) == (30, 40, 0)
    raw = postprocess(cates2, kernels2, mf2, [META, META], _cfg(), disjoint=False)
    assert raw[0].classes.tolist() == [1, 2]


def test_coco_label_map():
    """80-class head: bicycle (1) dropped, bus (5) -> car, person (0) -> pedestrian."""
    cates, kernels, mf = _outputs(num_classes=80)
    _cell(cates, kernels, 3, 5, 7, 1, 3.0, [1, 0])     # bicycle: not mapped
    _cell(cates, kernels, 3, 2, 12, 5, 2.0, [1, 0])    # bus
    _cell(cates, kernels, 2, 20, 2, 0, 1.0, [1, 0])    # person, same mask
    cfg = _cfg(num_classes=80, label_map={0: 2, 2: 1, 5: 1, 7: 1})
    _, scores, labels = decode_single([c[0] for c in cates], [k[0] for k in kernels], mf[0], META, cfg)
    np.testing.assert_array_equal(labels.numpy(), [1, 2])
    assert scores[0] == pytest.approx(1 / (1 + math.exp(-2.0)) / (1 + math.exp(-8.0)), rel=1e-5)


def test_label_map_validation():
    with pytest.raises(ValueError, match="label_map keys"):
        SOLOv2Config(num_classes=2, label_map={5: 1})
    with pytest.raises(ValueError, match="class_names"):
        SOLOv2Config(num_classes=80)
