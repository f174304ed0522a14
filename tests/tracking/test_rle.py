"""Crops, boxes, areas and centres from compressed RLEs equal those of the decoded masks."""

from __future__ import annotations

import numpy as np

from motskit.data import masks as mk
from motskit.tracking import association as A
from motskit.tracking import rle


def test_rle_crops_equal_decoded_frame_crops():
    rng = np.random.default_rng(0)
    h, w = 37, 53
    bm = np.zeros((7, h, w), bool)
    bm[0, 5:9, 3:20] = True
    bm[1] = rng.random((h, w)) > 0.8  # many runs, across columns
    bm[2, h - 3:, 10:14] = True  # touches the last row: runs continue into the next column
    bm[2, :2, 11:15] = True
    bm[3, :, 0] = True  # a full first column
    bm[4, h - 1, w - 1] = True  # the last pixel
    bm[5, 0, 0] = True  # the first pixel
    rles = mk.encode(bm)
    rles.append(mk.encode(np.zeros((1, h, w), bool))[0])  # empty
    full = np.concatenate([bm, np.zeros((1, h, w), bool)])
    got_c, got_b, got_a, got_cen = rle.crops(rles)
    want_c, want_b, want_a, want_cen = A.frame_crops(full, mk.mask_boxes(full))
    np.testing.assert_array_equal(got_a, want_a)
    np.testing.assert_array_equal(got_b[:6], want_b[:6])
    np.testing.assert_allclose(got_cen[:6], want_cen[:6])
    for k in range(6):
        np.testing.assert_array_equal(got_c[k], want_c[k])
    assert got_a[6] == 0 and np.isnan(got_cen[6]).all()


def test_counts_decodes_pycocotools_strings():
    bm = np.zeros((1, 4, 3), bool)
    bm[0, 1:3, 1] = True  # column-major: 5 zeros, 2 ones, 5 zeros
    assert rle.counts(mk.encode(bm)[0]["counts"]).tolist() == [5, 2, 5]


def test_batched_crops_equal_one_at_a_time_on_random_masks():
    # one call decodes all masks together: random blobs (edges touched, runs across columns),
    # empty masks in between and two frame sizes in the same call
    rng = np.random.default_rng(3)
    rles, want = [], []
    for k in range(24):
        h, w = (23, 31) if k % 2 else (40, 17)
        bm = np.zeros((1, h, w), bool)
        if k % 5 != 4:
            y0, x0 = rng.integers(0, h - 2), rng.integers(0, w - 2)
            bm[0, y0:y0 + rng.integers(1, h), x0:x0 + rng.integers(1, w)] = rng.random((1,)) > -1
            bm[0] &= rng.random((h, w)) > 0.3 * (k % 3)
        r = mk.encode(bm)[0]
        rles.append(r)
        want.append(A.frame_crops(bm, mk.mask_boxes(bm)))
    got_c, got_b, got_a, got_cen = rle.crops(rles)
    for k, (c, b, a, cen) in enumerate(want):
        assert got_a[k] == a[0]
        if a[0]:
            np.testing.assert_array_equal(got_b[k], b[0])
            np.testing.assert_array_equal(got_c[k], c[0])
            np.testing.assert_allclose(got_cen[k], cen[0], rtol=0, atol=1e-9)
        else:
            assert np.isnan(got_cen[k]).all() and got_c[k].size == 0
