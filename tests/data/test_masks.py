"""Mask helpers and the Detections container against numpy references."""

from __future__ import annotations

import numpy as np
import pytest

from motskit.data import masks as mk
from motskit.data.containers import Detections, Sequence


def random_masks(rng, n=6, h=23, w=31, empty=True):
    m = np.zeros((n, h, w), bool)
    for i in range(n):
        y0, x0 = rng.integers(0, h), rng.integers(0, w)
        m[i, y0:y0 + rng.integers(1, h), x0:x0 + rng.integers(1, w)] = True
        m[i] &= rng.random((h, w)) < 0.8
    if empty:
        m[-1] = False
    return m


def test_encode_decode_round_trip():
    rng = np.random.default_rng(0)
    m = random_masks(rng)
    rles = mk.encode(m)
    assert all(isinstance(r["counts"], str) for r in rles)
    assert np.array_equal(mk.decode(rles), m)
    assert np.array_equal(mk.decode(mk.encode(m[0])), m[:1])  # (H, W) input
    assert mk.encode(np.zeros((0, 4, 5), bool)) == []
    assert mk.decode([], (4, 5)).shape == (0, 4, 5)
    with pytest.raises(ValueError, match="needs size"):
        mk.decode([])


def _ref_boxes(m):
    out = np.zeros((len(m), 4), np.float32)
    for i, x in enumerate(m):
        ys, xs = np.nonzero(x)
        if len(ys):
            out[i] = (xs.min(), ys.min(), xs.max() + 1, ys.max() + 1)
    return out


def test_areas_boxes_centres_vs_numpy():
    rng = np.random.default_rng(1)
    m = random_masks(rng, n=8)
    rles = mk.encode(m)
    assert np.array_equal(mk.rle_area(rles), m.reshape(8, -1).sum(1))
    ref = _ref_boxes(m)
    assert np.array_equal(mk.mask_boxes(m), ref)
    assert np.array_equal(mk.rle_boxes(rles)[:-1], ref[:-1])  # empty mask: pycocotools gives zeros too
    assert np.array_equal(mk.rle_boxes(rles)[-1], np.zeros(4))
    cen = mk.mask_centres(m)
    for i in range(7):
        ys, xs = np.nonzero(m[i])
        assert cen[i] == pytest.approx([xs.mean(), ys.mean()], abs=1e-4)
    assert np.isnan(cen[-1]).all()
    assert mk.mask_centres(np.zeros((0, 3, 3), bool)).shape == (0, 2)
    assert mk.rle_area([]).shape == (0,) and mk.rle_boxes([]).shape == (0, 4)


def test_iou_ioa_merge_vs_numpy():
    rng = np.random.default_rng(2)
    a, b = random_masks(rng, 5, empty=False), random_masks(rng, 4, empty=False)
    ra, rb = mk.encode(a), mk.encode(b)
    inter = (a[:, None] & b[None]).reshape(5, 4, -1).sum(-1)
    union = (a[:, None] | b[None]).reshape(5, 4, -1).sum(-1)
    assert np.allclose(mk.rle_iou(ra, rb), inter / union)
    assert np.allclose(mk.rle_iou(ra, rb, crowd=True), inter / a.reshape(5, -1).sum(1)[:, None])
    assert mk.rle_iou([], rb).shape == (0, 4) and mk.rle_iou(ra, []).shape == (5, 0)
    merged = mk.rle_merge(ra)
    assert np.array_equal(mk.decode([merged])[0], a.any(0))
    empty = mk.rle_merge([])
    assert mk.rle_iou(ra, [empty], crowd=True).shape == (5, 1)
    assert (mk.rle_iou(ra, [empty], crowd=True) == 0).all()


def test_make_disjoint_higher_score_wins():
    m = np.zeros((3, 6, 6), bool)
    m[0, :4, :4] = True
    m[1, 2:, 2:] = True
    m[2, 3:5, 3:5] = True  # inside both
    out = mk.make_disjoint(m, np.array([0.5, 0.9, 0.7]))
    assert np.array_equal(out[1], m[1])  # highest score keeps everything
    assert np.array_equal(out[2], m[2] & ~m[1])  # fully covered by 1 -> empty
    assert not out[2].any()
    assert np.array_equal(out[0], m[0] & ~m[1])
    assert (out.sum(0) <= 1).all()
    # ties: lower index wins
    tie = mk.make_disjoint(m[:2], np.array([0.5, 0.5]))
    assert np.array_equal(tie[0], m[0]) and np.array_equal(tie[1], m[1] & ~m[0])


def test_detections_container():
    rng = np.random.default_rng(3)
    m = random_masks(rng, 4, empty=False)
    d = Detections.from_bitmaps(m, [1, 2, 1, 2], scores=[0.9, 0.8, 0.7, 0.6], ids=[5, 6, 7, 8])
    assert np.array_equal(d.areas, m.reshape(4, -1).sum(1))
    assert np.array_equal(d.boxes, _ref_boxes(m))
    assert d.centres.shape == (4, 2)
    d2 = Detections(d.height, d.width, d.classes, d.scores, d.ids, rles=d.get_rles())
    assert np.array_equal(d2.get_bitmaps(), m)  # derived from RLEs
    sub = d.select(np.array([True, False, True, False]))
    assert list(sub.ids) == [5, 7] and np.array_equal(sub.get_bitmaps(), m[[0, 2]])
    dj = d.disjoint()
    assert (dj.get_bitmaps().sum(0) <= 1).all()
    assert np.array_equal(dj.get_bitmaps()[0], m[0])  # highest score intact
    assert len(Detections.empty(4, 5)) == 0
    with pytest.raises(ValueError, match="bitmaps shape"):
        Detections(4, 5, [1], [1.0], [1], bitmaps=np.zeros((1, 4, 4), bool))
    with pytest.raises(ValueError, match="rles or bitmaps"):
        Detections(4, 5, [1], [1.0], [1])
    s = Sequence("x", 4, 5, {}, 3)
    assert len(s.frame(2)) == 0
