"""Clustering of raw Spatial Embeddings maps: hand-made maps with known answers, and both
paths of `cluster` (the CPU walk, `_cluster_cpu`, and the batched rounds of other devices,
`_cluster_batched`, run here on CPU tensors) against the per-candidate reference loop on the
same maps."""

import importlib
import math

import numpy as np
import pytest
import torch

from motskit.models.spatial_embeddings.cluster import _cluster_batched, cluster, coordinate_grid
from motskit.models.spatial_embeddings.cluster_ref import cluster_reference
from motskit.models.spatial_embeddings.synthetic import synthetic_prediction

cluster_mod = importlib.import_module("motskit.models.spatial_embeddings.cluster")  # the package exports the function
H, W = 24, 48


def unit(px: float) -> float:
    return px * 2 / 2047  # one pixel in embedding units (x; y is 1/1023, about the same)


def make_map(groups, h=H, w=W, bg_logit=-5.0):
    """groups: (mask (h, w) bool, target embedding (x, y), radius in embedding units,
    seed value or (h, w) array). Pixels of a group embed exactly at the target."""
    grid = coordinate_grid(h, w).double().numpy()
    off = np.zeros((2, h, w))
    sig = np.zeros((2, h, w))
    logit = np.full((h, w), bg_logit)
    for mask, target, radius, seed in groups:
        for a in range(2):
            off[a][mask] = np.arctanh(target[a] - grid[a][mask])
        sig[:, mask] = math.log(math.log(2) / radius ** 2) / 10
        sv = np.broadcast_to(np.asarray(seed, dtype=np.float64), (h, w))[mask]
        logit[mask] = np.log(sv / (1 - sv))
    return torch.from_numpy(np.concatenate([off, sig, logit[None]]).astype(np.float32))


def rect(r0, r1, c0, c1, h=H, w=W):
    m = np.zeros((h, w), dtype=bool)
    m[r0:r1, c0:c1] = True
    return m


def batched(pred, n_sigma=2, threshold=0.94, min_pixel=160, seed_channel=0, **kw):
    return _cluster_batched(pred, n_sigma, threshold, min_pixel, seed_channel, **kw)


def same(a, b):
    return torch.equal(a[0], b[0]) and torch.equal(a[1], b[1])


def both(pred, **kw):
    """Both paths equal the reference; returns the CPU path's result."""
    ref = cluster_reference(pred, **kw)
    a = cluster(pred, **kw)
    assert same(a, ref)
    assert same(batched(pred, **kw), ref)
    return a


def test_two_blobs_found_in_seed_order():
    a, b = rect(2, 12, 2, 20), rect(10, 22, 26, 46)  # 180 and 240 pixels
    pred = make_map([(a, (unit(10), 7 / 1023), unit(3), 0.97), (b, (unit(36), 16 / 1023), unit(3), 0.99)])
    imap, scores = both(pred, threshold=0.94, min_pixel=50)
    assert len(scores) == 2
    assert torch.equal(imap == 1, torch.from_numpy(b)) and torch.equal(imap == 2, torch.from_numpy(a))
    assert scores.tolist() == pytest.approx([0.99, 0.97], abs=1e-6)


def test_later_instance_overwrites_the_overlap():
    a = rect(2, 14, 2, 22)  # 240 px, embeds at ca
    b = rect(2, 14, 26, 46)  # 240 px, embeds at cb
    x = rect(2, 6, 2, 10)  # 32 px inside a, embedding between both centres: in both proposals
    ca, cb = (unit(10), 8 / 1023), (unit(16), 8 / 1023)
    mid = (unit(13), 8 / 1023)
    seed_a = np.where(x, 0.95, 0.99)
    pred = make_map([(a, ca, unit(4), seed_a), (b, cb, unit(4), 0.97), (x, mid, unit(4), 0.95)])
    imap, scores = both(pred, threshold=0.94, min_pixel=20)
    # a first (seed 0.99) takes a incl. x; b (0.97) is accepted with x in its proposal and
    # overwrites it: a keeps a minus x, b gets b plus x
    assert scores.tolist() == pytest.approx([0.99, 0.97], abs=1e-6)
    assert torch.equal(imap == 1, torch.from_numpy(a & ~x))
    assert torch.equal(imap == 2, torch.from_numpy(b | x))


def test_instance_overwritten_completely_is_dropped():
    a = rect(2, 8, 2, 12)  # 60 px, narrow proposal (only itself)
    b = rect(10, 22, 2, 40)  # 456 px, wide proposal that also holds a
    ca, cb = (unit(6), 5 / 1023), (unit(8), 6 / 1023)
    pred = make_map([(a, ca, unit(1), 0.99), (b, cb, unit(6), 0.97)])
    imap, scores = both(pred, threshold=0.94, min_pixel=30)
    assert scores.tolist() == pytest.approx([0.97], abs=1e-6)
    assert torch.equal(imap == 1, torch.from_numpy(a | b))
    assert int(imap.max()) == 1


@pytest.mark.parametrize("extra,expect", [(0, 0), (1, 1)])
def test_min_pixel_foreground_edge(extra, expect):
    a = rect(0, 10, 0, 10)  # 100 px
    m = a.copy()
    if extra:
        m[20, 40] = True  # one more foreground pixel, embedding far away (its own proposal)
    pred = make_map([(a, (unit(5), 5 / 1023), unit(4), 0.99)] +
                    ([(rect(20, 21, 40, 41), (unit(40), 20 / 1023), unit(0.5), 0.6)] if extra else []))
    imap, scores = both(pred, threshold=0.94, min_pixel=100)
    # |F| <= min_pixel: nothing; 101 px: the 100 px proposal is rejected (needs > min_pixel) -> nothing
    assert len(scores) == 0
    imap, scores = both(pred, threshold=0.94, min_pixel=99)
    assert len(scores) == expect + (1 - extra)  # 100 px > 99 accepted (with |F| = 100 > 99 or 101)


def test_proposal_size_edge_and_unclustered_stop():
    a = rect(0, 10, 0, 16)  # 160 px
    b = rect(12, 22, 20, 36)  # 160 px
    pred = make_map([(a, (unit(8), 5 / 1023), unit(4), 0.99), (b, (unit(28), 17 / 1023), unit(4), 0.98)])
    # proposals of exactly min_pixel are rejected, min_pixel - 1 accepted
    assert len(both(pred, threshold=0.9, min_pixel=160)[1]) == 0
    assert len(both(pred, threshold=0.9, min_pixel=159)[1]) == 2
    # after a is taken, 160 pixels stay unclustered: with min_pixel 160 the loop stops
    # before b even though b would pass every other test
    c = rect(12, 22, 20, 40)  # 200 px
    pred = make_map([(a, (unit(8), 5 / 1023), unit(4), 0.99), (c, (unit(28), 17 / 1023), unit(6), 0.98)])
    assert len(both(pred, threshold=0.9, min_pixel=150)[1]) == 2
    # a (200 px) and y (20 px inside a, embedding between both centres: in a's and d's
    # proposals) are taken first; 150 px (d) stay unclustered. d's proposal (d + y, 170 px,
    # 149 unclustered) would pass, but with min_pixel 160 the loop stops before it.
    big, y = rect(0, 10, 0, 20), rect(0, 2, 0, 10)
    d = rect(12, 22, 20, 35)
    ca, cd = (unit(10), 5 / 1023), (unit(16), 5 / 1023)
    groups = [(big, ca, unit(4), np.where(y, 0.95, 0.99)), (d, cd, unit(4), 0.98), (y, (unit(13), 5 / 1023), unit(4), 0.95)]
    pred = make_map(groups)
    imap, scores = both(pred, threshold=0.9, min_pixel=160)
    assert len(scores) == 1 and torch.equal(imap == 1, torch.from_numpy(big))
    imap, scores = both(pred, threshold=0.9, min_pixel=140)
    assert len(scores) == 2 and torch.equal(imap == 2, torch.from_numpy(d | y))


def test_threshold_stop():
    a, b = rect(2, 12, 2, 20), rect(10, 22, 26, 46)
    for sb, n in ((0.93, 1), (0.95, 2)):
        pred = make_map([(a, (unit(10), 7 / 1023), unit(3), 0.99), (b, (unit(36), 16 / 1023), unit(3), sb)])
        assert len(both(pred, threshold=0.94, min_pixel=50)[1]) == n


def test_tied_seeds_visit_in_row_major_order():
    # two blobs with the same seed everywhere: the first foreground pixel in row-major order
    # seeds first, so the lower blob (starting at row 1) gets id 1 even though it is on the right
    a, b = rect(5, 15, 2, 20), rect(1, 11, 28, 46)
    pred = make_map([(a, (unit(10), 9 / 1023), unit(3), 0.96), (b, (unit(36), 5 / 1023), unit(3), 0.96)])
    imap, _ = both(pred, threshold=0.94, min_pixel=50)
    assert torch.equal(imap == 1, torch.from_numpy(b))


def test_empty_and_background_only():
    pred = make_map([])
    imap, scores = both(pred, threshold=0.94, min_pixel=0)
    assert imap.shape == (H, W) and int(imap.max()) == 0 and scores.numel() == 0


@pytest.mark.parametrize("seed", range(4))
def test_matches_reference_on_synthetic_maps(seed):
    pred = synthetic_prediction(h=64, w=256, n_objects=3 + 2 * seed, seed=seed, scatter=0.1 + 0.2 * seed)
    for thr, mp in ((0.94, 160), (0.7, 20)):
        imap, scores = both(pred, threshold=thr, min_pixel=mp)
        assert int(imap.max()) == len(scores)


def test_small_prefix_same_result():
    pred = synthetic_prediction(h=64, w=200, n_objects=6, seed=3, scatter=0.5)
    ref = cluster_reference(pred, threshold=0.8, min_pixel=20)
    for prefix in (1, 3, 17):
        assert same(cluster(pred, threshold=0.8, min_pixel=20, prefix=prefix), ref)
        assert same(batched(pred, threshold=0.8, min_pixel=20, prefix=prefix), ref)


def test_second_seed_channel_and_n_sigma_1():
    a = rect(2, 12, 2, 20)
    p = make_map([(a, (unit(10), 7 / 1023), unit(3), 0.99)])
    two = torch.cat([p, torch.full((1, H, W), -5.0)])  # class 0 empty, class 1 = the blob
    two[4], two[5] = -5.0, p[4]
    imap, scores = both(two, threshold=0.94, min_pixel=50, seed_channel=1)
    assert torch.equal(imap == 1, torch.from_numpy(a))
    one = torch.cat([p[0:3], p[4:5]])  # n_sigma 1: the x sigma for both axes
    imap, scores = both(one, n_sigma=1, threshold=0.94, min_pixel=50)
    assert len(scores) == 1


def test_half_precision_map_is_clustered_in_float32():
    pred = synthetic_prediction(h=48, w=160, n_objects=3, seed=1, scatter=0.1)
    half = pred.to(torch.bfloat16)
    ref = cluster_reference(half.float(), threshold=0.9, min_pixel=20)
    assert same(cluster(half, threshold=0.9, min_pixel=20), ref) and len(ref[1]) > 0
    assert same(batched(half, threshold=0.9, min_pixel=20), ref)


@pytest.mark.parametrize("direct_seeds", [0, 80, 10 ** 9])
def test_band_index_and_direct_paths_match_reference(direct_seeds):
    # batched path; many visited seeds (wide scatter): 0 builds the e_x band index before the first batch,
    # 80 after 47 / 74 seeds were tested (state reordered mid-run), 10**9 never (all pixels tested)
    for seed, thr, mp in ((5, 0.8, 20), (6, 0.94, 40)):
        pred = synthetic_prediction(h=80, w=320, n_objects=10, seed=seed, scatter=0.6)
        st: dict = {}
        ref = cluster_reference(pred, threshold=thr, min_pixel=mp, stats=st)
        assert st["seeds"] > 20  # the case the batching is for
        assert same(batched(pred, threshold=thr, min_pixel=mp, direct_seeds=direct_seeds, prefix=64), ref)


def test_exp_cutoff_is_exact_next_to_ln2():
    from motskit.models.spatial_embeddings.cluster import _exp_cutoff

    t = _exp_cutoff("cpu")
    assert t is not None and abs(t - math.log(2)) < 1e-6
    ln2 = torch.tensor(math.log(2.0), dtype=torch.float32)
    vals = (ln2.view(torch.int32) + torch.arange(-300, 301, dtype=torch.int32)).view(torch.float32)
    vals = torch.cat([vals, torch.tensor([0.0, 1e-30, 0.5, 1.0, 80.0, float("inf")])])
    # the reference's test, evaluated elementwise in a long vector (vectorised loop) and one by one
    assert torch.equal(torch.exp(-1 * vals) > 0.5, vals < t)
    assert all(bool(torch.exp(-1 * v[None]) > 0.5) == bool(v < t) for v in vals[295:306])
    assert not bool(torch.tensor(float("nan")) < t)  # a NaN exponent fails both tests


def test_nonfinite_bandwidth_seed_is_clustered_but_rejected():
    # sigma so large that exp(10 sigma) = inf: the seed's own term is 0 * inf = NaN, so its
    # proposal is empty (rejected), yet it is marked clustered; the next seed of a (same seed
    # value, next in row-major order) takes all of a, that pixel included
    a, b = rect(2, 12, 2, 20), rect(10, 22, 26, 46)
    pred = make_map([(a, (unit(10), 7 / 1023), unit(3), 0.99), (b, (unit(36), 16 / 1023), unit(3), 0.97)])
    pred[2:4, 2, 2] = 20.0  # the top seed of a (0.99, first in row-major order)
    st: dict = {}
    cluster_reference(pred, threshold=0.94, min_pixel=50, stats=st)
    assert st["seeds"] == 3
    imap, scores = both(pred, threshold=0.94, min_pixel=50)
    assert scores.tolist() == pytest.approx([0.99, 0.97], abs=1e-6)
    assert torch.equal(imap == 1, torch.from_numpy(a)) and torch.equal(imap == 2, torch.from_numpy(b))


@pytest.mark.parametrize("tile,seg,gap", [(16, 32, 0), (16, 64, 4), (64, 16, 1)])
def test_cpu_tiles_boxes_and_spans_match_reference(monkeypatch, tile, seg, gap):
    # small tiles and boxes: a seed's bound meets several runs of boxes, tested as separate
    # slices (gap 0) or merged; the slices together hold fewer pixels than the foreground
    monkeypatch.setattr(cluster_mod, "_TILE", tile)
    monkeypatch.setattr(cluster_mod, "_SEG", seg)
    monkeypatch.setattr(cluster_mod, "_GAP", gap)
    sizes = []
    test_np = cluster_mod._test_np
    monkeypatch.setattr(cluster_mod, "_test_np", lambda ex, *a: sizes.append(ex.size) or test_np(ex, *a))
    for seed, thr, mp in ((5, 0.8, 20), (6, 0.94, 40), (2, 0.9, 10)):
        pred = synthetic_prediction(h=80, w=320, n_objects=10, seed=seed, scatter=0.6, clutter=20)
        st: dict = {}
        ref = cluster_reference(pred, threshold=thr, min_pixel=mp, stats=st)
        sizes.clear()
        assert same(cluster(pred, threshold=thr, min_pixel=mp), ref) and len(ref[1]) > 0
        assert len(sizes) > st["seeds"]  # some seed tested on more than one slice
        assert sum(sizes) < st["seeds"] * st["foreground"] / 2


def test_cpu_tied_seeds_in_different_tiles(monkeypatch):
    # tiles of 16 columns: the right blob's pixels come after the left one's in the CPU pixel
    # order, yet its first pixel is the first in row-major order among the tied seeds
    monkeypatch.setattr(cluster_mod, "_TILE", 16)
    a, b = rect(5, 15, 2, 20), rect(1, 11, 28, 46)
    pred = make_map([(a, (unit(10), 9 / 1023), unit(3), 0.96), (b, (unit(36), 5 / 1023), unit(3), 0.96)])
    imap, _ = both(pred, threshold=0.94, min_pixel=50)
    assert torch.equal(imap == 1, torch.from_numpy(b))


def test_exp_evaluated_without_a_cutoff(monkeypatch):
    # a device whose exp gave no clean cut-off next to ln 2: both paths evaluate exp(-a) > 0.5
    monkeypatch.setattr(cluster_mod, "_exp_cutoff", lambda device: None)
    pred = synthetic_prediction(h=64, w=256, n_objects=6, seed=4, scatter=0.4)
    imap, scores = both(pred, threshold=0.8, min_pixel=20)
    assert len(scores) > 1


def test_nan_embeddings_and_bandwidths_match_reference():
    # NaN embeddings (a pixel that fails every test, also as a seed) and a NaN bandwidth:
    # the CPU path's bounding boxes ignore them and still hold every pixel that can pass
    pred = synthetic_prediction(h=64, w=256, n_objects=5, seed=7, scatter=0.2)
    seeds = torch.nonzero(torch.sigmoid(pred[4]) > 0.94)
    for k, (r, c) in enumerate(seeds[::97].tolist()):
        pred[k % 2, r, c] = float("nan")
    r, c = seeds[len(seeds) // 2].tolist()
    pred[2, r, c] = float("nan")
    pred[4, r, c] = 9.0  # the top seed: its proposal is empty
    st: dict = {}
    imap, scores = both(pred, threshold=0.9, min_pixel=20)
    cluster_reference(pred, threshold=0.9, min_pixel=20, stats=st)
    assert len(scores) > 1 and st["seeds"] > len(scores)
