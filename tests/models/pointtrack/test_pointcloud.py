"""Point clouds: a hand-computed frame, the batched torch builder against the numpy
per-object reference (same ranks -> same features), seeding, edge cases, crops."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from motskit.models.pointtrack.config import CATEGORY_CODES, PointCloudConfig
from motskit.models.pointtrack.dataset import crop_point_clouds, extract_crops
from motskit.models.pointtrack.pointcloud import build_point_clouds, sample_ranks
from motskit.models.pointtrack.pointcloud_ref import point_cloud_ref, point_clouds_ref


def hand_frame():
    """8x10 frame. A (car): rows 1-5, cols 2-6 minus the corner (1, 2): 24 px, box h=w=5,
    grown by int(0.2*5)=1 -> crop rows 0-6, cols 1-7 (49 px, 25 environment px).
    B (car) rows 0-1 cols 7-9, C (pedestrian) rows 6-7 cols 0-1, D (ignore) the pixel (1, 2)."""
    H, W = 8, 10
    yy, xx = np.mgrid[:H, :W]
    img = np.stack([yy * 10 + xx, 100 + yy, 200 + xx], axis=2).astype(np.uint8)
    m = np.zeros((4, H, W), bool)
    m[0, 1:6, 2:7] = True
    m[0, 1, 2] = False
    m[1, 0:2, 7:10] = True
    m[2, 6:8, 0:2] = True
    m[3, 1, 2] = True
    return img, m, np.array([1, 1, 2, 10])


def test_hand_computed_frame():
    img, m, cls = hand_frame()
    cfg = PointCloudConfig(n_fg=3, n_env=5)
    fg_idx = torch.tensor([[0, 4, 23]])
    env_idx = torch.tensor([[0, 6, 8, 18, 9]])
    pc = build_point_clouds(torch.from_numpy(img), torch.from_numpy(m), torch.from_numpy(cls), cfg,
                            select=torch.tensor([0]), fg_idx=fg_idx, env_idx=env_idx)
    assert pc.fg_count.tolist() == [24] and pc.env_count.tolist() == [25]
    cy, cx = 74 / 24, 98 / 24
    assert pc.centres[0].tolist() == pytest.approx([cy, cx], abs=1e-12)
    assert pc.boxes[0].tolist() == [2, 1, 7, 6]

    def feat(y, x):
        return [(y * 10 + x) / 255, (100 + y) / 255, (200 + x) / 255, (y - cy) / 128, (x - cx) / 128]

    want_fg = [feat(1, 3), feat(2, 2), feat(5, 6)]
    np.testing.assert_allclose(pc.fg[0].numpy(), want_fg, atol=1e-6)
    # env ranks 0 -> (0,1) background, 6 -> (0,7) B, 8 -> (1,2) ignore, 18 -> (6,1) C, 9 -> (1,7) B
    codes = np.asarray(CATEGORY_CODES)
    want_env = [feat(0, 1) + list(codes[0]), feat(0, 7) + list(codes[2]), feat(1, 2) + list(codes[5]),
                feat(6, 1) + list(codes[4]), feat(1, 7) + list(codes[2])]
    np.testing.assert_allclose(pc.env[0].numpy(), want_env, atol=1e-6)
    # box code: (2,1,7,6) / (10, 8) -> cx .45, cy .4375, w+1 1.5, h+1 1.625, x100
    v = [45.0, 43.75, 150.0, 162.5]
    a = [vi / 1000 ** (k / 8) for vi in v for k in range(8)]
    np.testing.assert_allclose(pc.box[0].numpy(), [math.sin(t) for t in a] + [math.cos(t) for t in a], atol=2e-5)
    # PointTrack's codes: other classes and ignore are background
    pc2 = build_point_clouds(torch.from_numpy(img), torch.from_numpy(m), torch.from_numpy(cls),
                             PointCloudConfig(n_fg=3, n_env=5, class_aware=False), select=torch.tensor([0]),
                             fg_idx=fg_idx, env_idx=env_idx)
    np.testing.assert_allclose(pc2.env[0, :, 5:].numpy(), codes[[0, 2, 0, 0, 2]], atol=1e-7)
    # the fixed 1242x375 normaliser
    pc3 = build_point_clouds(torch.from_numpy(img), torch.from_numpy(m), torch.from_numpy(cls),
                             PointCloudConfig(n_fg=3, n_env=5, box_norm="kitti"), select=torch.tensor([0]),
                             fg_idx=fg_idx, env_idx=env_idx)
    assert pc3.box[0, 0].item() == pytest.approx(math.sin(100 * (4.5 / 1242)), abs=1e-6)


def random_frame(seed, n=9, H=60, W=90, overlap=True):
    rng = np.random.default_rng(seed)
    img = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
    m = np.zeros((n, H, W), bool)
    for i in range(n):
        h, w = rng.integers(3, 30), rng.integers(3, 40)
        y, x = rng.integers(0, H - h), rng.integers(0, W - w)
        yy, xx = np.ogrid[:h, :w]
        m[i, y:y + h, x:x + w] = ((yy - h / 2) ** 2 / (h / 2) ** 2 + (xx - w / 2) ** 2 / (w / 2) ** 2) < 1.2
        m[i, y, x] = True  # never empty
    if not overlap:
        for i in range(1, n):
            m[i] &= ~m[:i].any(0)
    m[0, :, -3:] = True  # touches the border: clipping
    cls = rng.choice([1, 2, 10], n)
    return img, m, cls


@pytest.mark.parametrize("seed,aware,norm", [(0, True, "image"), (1, False, "kitti"), (2, True, "image")])
def test_batched_equals_reference(seed, aware, norm):
    """The batched sampler's points, given to the numpy reference (which turns them into
    ranks in its own pixel lists, so every point must be on them), give the same features;
    and those ranks injected into the batched builder give the same points again."""
    img, m, cls = random_frame(seed)
    cfg = PointCloudConfig(n_fg=64, n_env=32, class_aware=aware, box_norm=norm)
    g = torch.Generator().manual_seed(seed)
    args = (torch.from_numpy(img), torch.from_numpy(m), torch.from_numpy(cls), cfg)
    pc = build_point_clouds(*args, g)
    fg, env, box = point_clouds_ref(img, m, cls, cfg, fg_pix=pc.fg_pix.numpy(), env_pix=pc.env_pix.numpy())
    np.testing.assert_allclose(pc.fg.numpy(), fg, atol=1e-6, rtol=0)
    np.testing.assert_allclose(pc.env.numpy(), env, atol=1e-6, rtol=0)
    np.testing.assert_allclose(pc.box.numpy(), box, atol=1e-5, rtol=0)
    ranks = [point_cloud_ref(img, m, cls, i, cfg, fg_pix=pc.fg_pix[i].numpy(), env_pix=pc.env_pix[i].numpy())
             for i in range(len(m))]
    for i, r in enumerate(ranks):
        np.testing.assert_allclose(pc.centres[i].numpy(), r["centre"], atol=1e-9)
        assert pc.fg_count[i] == m[i].sum()
    exact = build_point_clouds(*args, fg_idx=torch.from_numpy(np.stack([r["fg_idx"] for r in ranks])),
                               env_idx=torch.from_numpy(np.stack([r["env_idx"] for r in ranks])))
    assert torch.equal(exact.fg_pix, pc.fg_pix) and torch.equal(exact.env_pix[pc.env_count > 0], pc.env_pix[pc.env_count > 0])
    for name in ("fg", "env", "box", "centres", "fg_count", "env_count"):
        torch.testing.assert_close(getattr(exact, name), getattr(pc, name), atol=0, rtol=0)
    # ranks drawn for the exact path give the reference's features too
    ex = build_point_clouds(*args, fg_idx=sample_ranks(pc.fg_count, 64, g), env_idx=sample_ranks(pc.env_count, 32, g))
    fg, env, _ = point_clouds_ref(img, m, cls, cfg, ex.fg_idx.numpy(), ex.env_idx.numpy())
    np.testing.assert_allclose(ex.fg.numpy(), fg, atol=1e-6, rtol=0)
    np.testing.assert_allclose(ex.env.numpy(), env, atol=1e-6, rtol=0)


def test_boxes_given_and_select_match_full_run():
    img, m, cls = random_frame(3)
    cfg = PointCloudConfig(n_fg=16, n_env=8)
    it, mt, ct = torch.from_numpy(img), torch.from_numpy(m), torch.from_numpy(cls)
    full = build_point_clouds(it, mt, ct, cfg, torch.Generator().manual_seed(0))
    from motskit.data.masks import mask_boxes
    boxes = torch.from_numpy(mask_boxes(m).astype(np.int64))
    # the same seed with the boxes given samples the same points
    given = build_point_clouds(it, mt, ct, cfg, torch.Generator().manual_seed(0), boxes=boxes)
    assert torch.equal(given.fg_pix, full.fg_pix) and torch.equal(given.env_pix, full.env_pix)
    sel = torch.tensor([4, 1])
    sub = build_point_clouds(it, mt, ct, cfg, select=sel, boxes=boxes, fg_pix=full.fg_pix[sel], env_pix=full.env_pix[sel])
    for name in ("fg", "env", "box", "centres"):
        torch.testing.assert_close(getattr(sub, name), getattr(full, name)[sel], atol=0, rtol=0)


def _hist_test(pix, allowed, n):
    """pix: samples; allowed: the pixel list; uniform within 5 binomial sigmas, nothing else."""
    assert np.isin(pix, allowed).all()
    hist = np.array([(pix == a).sum() for a in allowed])
    p = 1 / len(allowed)
    assert np.all(np.abs(hist - n * p) < 5 * np.sqrt(n * p * (1 - p)) + 1), hist


def test_acceptance_sampling_is_uniform_over_the_pixel_lists():
    """Sampling with replacement from the mask pixels / the grown box minus the mask: every
    pixel equally often (binomial bounds), incl. the exact fallback for masks that cover a
    tiny part of their box and environments that are a tiny part of the grown box."""
    H, W = 40, 50
    img = np.zeros((H, W, 3), np.uint8)
    m = np.zeros((3, H, W), bool)
    m[0, 10:13, 20:22] = True  # 6 px in a 3x2 box (fill 1), grown by 0 rows/cols
    m[0, 12, 23] = True  # -> box 3x4, fill 7/12
    m[1, 0, 0] = m[1, 30, 30] = True  # 2 px in a 31x31 box: acceptance 2/961 -> exact lists
    m[2, 15:40, 35:50] = True  # touches the corner: grown box clipped, env = 5 x 15 + ... px
    m[2, 39, 49] = True
    cfg = PointCloudConfig(n_fg=20000, n_env=20000)
    pc = build_point_clouds(torch.from_numpy(img), torch.from_numpy(m), torch.tensor([1, 2, 1]), cfg,
                            torch.Generator().manual_seed(3))
    flat = np.arange(H * W).reshape(H, W)
    for i in range(3):
        ys, xs = np.nonzero(m[i])
        y0, y1, x0, x1 = ys.min(), ys.max(), xs.min(), xs.max()
        gy, gx = int(0.2 * (y1 - y0 + 1)), int(0.2 * (x1 - x0 + 1))
        sl = slice(max(y0 - gy, 0), min(y1 + gy, H - 1) + 1), slice(max(x0 - gx, 0), min(x1 + gx, W - 1) + 1)
        _hist_test(pc.fg_pix[i].numpy(), flat[m[i]], cfg.n_fg)
        env = flat[sl][~m[i][sl]]
        assert pc.env_count[i] == len(env)
        _hist_test(pc.env_pix[i].numpy(), env, cfg.n_env)


def test_points_lie_on_mask_and_environment():
    img, m, cls = random_frame(4, overlap=False)
    cfg = PointCloudConfig(n_fg=200, n_env=100)
    pc = build_point_clouds(torch.from_numpy(img), torch.from_numpy(m), torch.from_numpy(cls), cfg,
                            torch.Generator().manual_seed(1))
    for i in range(len(m)):
        cy, cx = pc.centres[i].tolist()
        fy = np.rint(pc.fg[i, :, 3].numpy() * 128 + cy).astype(int)
        fx = np.rint(pc.fg[i, :, 4].numpy() * 128 + cx).astype(int)
        assert m[i][fy, fx].all()
        if pc.env_count[i] > 0:
            ey = np.rint(pc.env[i, :, 3].numpy() * 128 + cy).astype(int)
            ex = np.rint(pc.env[i, :, 4].numpy() * 128 + cx).astype(int)
            assert not m[i][ey, ex].any()


def test_seeded_generator_reproducible():
    img, m, cls = random_frame(5)
    cfg = PointCloudConfig(n_fg=32, n_env=16)
    args = (torch.from_numpy(img), torch.from_numpy(m), torch.from_numpy(cls), cfg)
    a = build_point_clouds(*args, torch.Generator().manual_seed(7))
    b = build_point_clouds(*args, torch.Generator().manual_seed(7))
    c = build_point_clouds(*args, torch.Generator().manual_seed(8))
    assert torch.equal(a.fg, b.fg) and torch.equal(a.env, b.env) and torch.equal(a.fg_pix, b.fg_pix)
    assert not torch.equal(a.fg_pix, c.fg_pix)
    # training jitter is seeded too and only touches the offsets
    ta = build_point_clouds(*args, torch.Generator().manual_seed(7), train=True)
    tb = build_point_clouds(*args, torch.Generator().manual_seed(7), train=True)
    assert torch.equal(ta.fg, tb.fg)
    assert torch.equal(ta.fg[..., :3], a.fg[..., :3]) and not torch.equal(ta.fg[..., 3:], a.fg[..., 3:])


def test_sample_ranks_uniform_and_in_range():
    counts = torch.tensor([1, 3, 0, 1000])
    r = sample_ranks(counts, 30000, torch.Generator().manual_seed(0))
    assert (r[0] == 0).all() and (r[2] == 0).all()
    assert r[3].max() < 1000 and r[3].min() >= 0
    hist = torch.bincount(r[1], minlength=3).numpy()
    assert np.all(np.abs(hist - 10000) < 500)  # 5 sigma of a binomial(30000, 1/3)


def test_empty_environment_and_empty_mask_are_zero():
    H, W = 6, 7
    img = np.full((H, W, 3), 50, np.uint8)
    m = np.zeros((2, H, W), bool)
    m[0] = True  # the whole image: the crop has no environment pixel
    cfg = PointCloudConfig(n_fg=5, n_env=4)
    pc = build_point_clouds(torch.from_numpy(img), torch.from_numpy(m), torch.tensor([1, 1]), cfg,
                            torch.Generator().manual_seed(0))
    assert pc.env_count.tolist() == [0, 0]
    assert torch.count_nonzero(pc.env) == 0
    assert torch.count_nonzero(pc.fg[1]) == 0 and torch.count_nonzero(pc.box[1]) == 0
    np.testing.assert_allclose(pc.fg[0, :, :3].numpy(), 50 / 255, atol=1e-7)
    ref = point_cloud_ref(img, m, np.array([1, 1]), 0, cfg, fg_pix=pc.fg_pix[0].numpy())
    np.testing.assert_allclose(pc.fg[0].numpy(), ref["fg"], atol=1e-6)
    assert not ref["env"].any()


def test_bad_input_errors():
    img, m, cls = random_frame(6)
    cfg = PointCloudConfig(n_fg=4, n_env=4)
    with pytest.raises(ValueError, match="classes"):
        build_point_clouds(torch.from_numpy(img), torch.from_numpy(m), torch.tensor([1]), cfg)
    with pytest.raises(ValueError, match="must be"):
        build_point_clouds(torch.from_numpy(img[:5]), torch.from_numpy(m), torch.from_numpy(cls), cfg)
    with pytest.raises(ValueError, match="beyond"):
        build_point_clouds(torch.from_numpy(img), torch.from_numpy(m), torch.from_numpy(cls), cfg,
                           fg_idx=torch.full((len(m), 4), 10**6), env_idx=torch.zeros((len(m), 4), dtype=torch.long))
    pc = build_point_clouds(torch.from_numpy(img), torch.from_numpy(m), torch.from_numpy(cls), cfg,
                            torch.Generator().manual_seed(0))
    with pytest.raises(ValueError, match="not on the objects"):  # environment points as foreground
        build_point_clouds(torch.from_numpy(img), torch.from_numpy(m), torch.from_numpy(cls), cfg,
                           fg_pix=pc.env_pix, env_pix=pc.env_pix)
    with pytest.raises(ValueError, match="outside the image"):
        build_point_clouds(torch.from_numpy(img), torch.from_numpy(m), torch.from_numpy(cls), cfg,
                           fg_pix=pc.fg_pix + 10**7, env_pix=pc.env_pix)


def test_crops_give_the_frame_features():
    """Training crops (dataset.py), batched, give the frame builder's features for the same ranks."""
    img, m, cls = random_frame(7, overlap=False)
    for aware in (True, False):
        cfg = PointCloudConfig(n_fg=16, n_env=8, class_aware=aware)
        which = [i for i in range(len(m)) if cls[i] != 10]
        crops = extract_crops(img, m, cls, which, cfg.grow)
        args = (torch.from_numpy(img), torch.from_numpy(m), torch.from_numpy(cls), cfg)
        counts = build_point_clouds(*args, torch.Generator().manual_seed(0))
        g = torch.Generator().manual_seed(1)
        full = build_point_clouds(*args, fg_idx=sample_ranks(counts.fg_count, 16, g),
                                  env_idx=sample_ranks(counts.env_count, 8, g))
        sel = torch.tensor(which)
        sampled = crop_point_clouds([crops[i] for i in which], cfg, torch.Generator().manual_seed(0))
        assert torch.equal(sampled.fg_count, full.fg_count[sel]) and torch.equal(sampled.env_count, full.env_count[sel])
        pc = crop_point_clouds([crops[i] for i in which], cfg, fg_idx=full.fg_idx[sel], env_idx=full.env_idx[sel])
        torch.testing.assert_close(pc.fg, full.fg[sel], atol=1e-6, rtol=0)
        torch.testing.assert_close(pc.env, full.env[sel], atol=1e-6, rtol=0)
        torch.testing.assert_close(pc.box, full.box[sel], atol=1e-5, rtol=0)
        torch.testing.assert_close(pc.centres, full.centres[sel], atol=1e-9, rtol=0)
        assert torch.equal(pc.boxes, full.boxes[sel])
        assert torch.equal(pc.fg_pix, full.fg_pix[sel]) and torch.equal(pc.env_pix, full.env_pix[sel])


def test_rle_masks_give_the_bitmaps_points():
    """Masks read from their RLEs without decoding (RLEMasks): the same seed gives the same
    points, counts, centres and features as the bitmaps (compressed and uncompressed counts,
    an empty mask, masks touching the border); mask_boxes equals the numpy boxes."""
    from pycocotools import mask as mask_utils

    from motskit.data import masks as mk
    from motskit.models.pointtrack.pointcloud import RLEMasks, mask_boxes

    img, m, cls = random_frame(8, W=91)  # odd width: byte-wise row scan in mask_boxes
    m[2] = False
    m[4, -1, :] = True
    cfg = PointCloudConfig(n_fg=48, n_env=24)
    rles = mk.encode(m)
    it, mt, ct = torch.from_numpy(img), torch.from_numpy(m), torch.from_numpy(cls)
    assert torch.equal(mask_boxes(mt.view(torch.uint8)), torch.from_numpy(mk.mask_boxes(m).astype(np.int64)))
    a = build_point_clouds(it, mt, ct, cfg, torch.Generator().manual_seed(4))
    raw = [{"size": r["size"], "counts": mask_utils.decode(r).flatten(order="F")} for r in rles]  # uncompressed
    raw = [{"size": r["size"], "counts": np.diff(np.flatnonzero(np.diff(np.r_[0, r["counts"], 2])), prepend=0).tolist()}
           for r in raw]
    for src in (RLEMasks(rles, m.shape[1:]), RLEMasks(raw, m.shape[1:])):
        b = build_point_clouds(it, src, ct, cfg, torch.Generator().manual_seed(4))
        for f in ("fg", "env", "box", "fg_pix", "env_pix", "fg_count", "env_count", "centres", "boxes"):
            assert torch.equal(getattr(a, f), getattr(b, f)), f
    with pytest.raises(ValueError, match="cover"):
        RLEMasks(rles, (m.shape[1], m.shape[2] + 1))


def test_lemire_cells_are_exactly_uniform():
    """The sampler's candidate map (`_cells`) over every 31-bit draw: each (row, col) cell of
    an h x w region gets exactly (2^16 div h) * (2^15 div w) accepted draws (checked part by
    part: all 2^16 low parts for the rows, all 2^15 high parts for the columns)."""
    from motskit.models.pointtrack.pointcloud import _cells, _int32_constants

    c = _int32_constants(torch.device("cpu"))
    for h, w in ((1, 1), (3, 7), (180, 432), (375, 1242), (2 ** 15, 2 ** 15), (1000, 5)):
        hh, ww = torch.tensor([[h]], dtype=torch.int32), torch.tensor([[w]], dtype=torch.int32)
        th, tw = torch.tensor([[2 ** 16 % h]], dtype=torch.int32), torch.tensor([[2 ** 15 % w]], dtype=torch.int32)
        lo = torch.arange(2 ** 16, dtype=torch.int32)[None] | (5 << 16)  # every low part, a fixed high part
        row, col, ok = _cells(lo.clone(), hh, ww, th, tw, c)
        assert (col == (5 * w) >> 15).all() and row.min() >= 0 and row.max() < h
        assert torch.equal(torch.bincount(row[ok == 1], minlength=h), torch.full((h,), 2 ** 16 // h))
        hi = (torch.arange(2 ** 15, dtype=torch.int32)[None] << 16) | 7  # every high part, a fixed low part
        row, col, ok = _cells(hi.clone(), hh, ww, th, tw, c)
        assert (row == (7 * h) >> 16).all() and col.min() >= 0 and col.max() < w
        assert torch.equal(torch.bincount(col[ok == 1], minlength=w), torch.full((w,), 2 ** 15 // w))
        # rejected parts are exactly the 2^b mod h (w) lowest fractions
        assert int((ok == 0).sum()) == 2 ** 15 % w


def test_sampling_in_many_rounds_is_uniform_and_seeded():
    """A thin mask (5% of its box) asks for several rounds of candidates (each capped at
    2.5 n): still every pixel equally often; the same seed gives the same points, bitmaps or
    RLEs, and another seed other points."""
    from motskit.data import masks as mk
    from motskit.models.pointtrack.pointcloud import RLEMasks

    H, W = 50, 60
    img = np.zeros((H, W, 3), np.uint8)
    m = np.zeros((2, H, W), bool)
    for i in range(40):  # 2-pixel-wide diagonal in a 40 x 40 box: 80 of 1600 pixels
        m[0, 5 + i, 10 + i] = m[0, 5 + i, min(10 + i + 1, 49)] = True
    m[1, 30:45, 0:20] = True
    cfg = PointCloudConfig(n_fg=8000, n_env=8000)
    args = (torch.from_numpy(img), torch.from_numpy(m), torch.tensor([1, 2]), cfg)
    pc = build_point_clouds(*args, torch.Generator().manual_seed(11))
    flat = np.arange(H * W).reshape(H, W)
    _hist_test(pc.fg_pix[0].numpy(), flat[m[0]], cfg.n_fg)
    ys, xs = np.nonzero(m[0])
    gy, gx = int(0.2 * (ys.max() - ys.min() + 1)), int(0.2 * (xs.max() - xs.min() + 1))
    sl = (slice(max(ys.min() - gy, 0), min(ys.max() + gy, H - 1) + 1), slice(max(xs.min() - gx, 0), min(xs.max() + gx, W - 1) + 1))
    _hist_test(pc.env_pix[0].numpy(), flat[sl][~m[0][sl]], cfg.n_env)
    again = build_point_clouds(*args, torch.Generator().manual_seed(11))
    rle = build_point_clouds(args[0], RLEMasks(mk.encode(m), (H, W)), *args[2:], torch.Generator().manual_seed(11))
    other = build_point_clouds(*args, torch.Generator().manual_seed(12))
    for f in ("fg_pix", "env_pix", "fg", "env"):
        assert torch.equal(getattr(again, f), getattr(pc, f)) and torch.equal(getattr(rle, f), getattr(pc, f)), f
    assert not torch.equal(other.fg_pix, pc.fg_pix)


def test_features_are_views_of_one_channel_first_buffer():
    """fg / env are (K, n, C) views of one (K, 8, n) buffer; the network gives the same
    embeddings from them as from contiguous copies."""
    from motskit.models.pointtrack.network import PointTrackNet

    img, m, cls = random_frame(9)
    cfg = PointCloudConfig(n_fg=40, n_env=20)
    pc = build_point_clouds(torch.from_numpy(img), torch.from_numpy(m), torch.from_numpy(cls), cfg,
                            torch.Generator().manual_seed(0))
    assert pc.fg.shape == (len(m), 40, 5) and pc.env.shape == (len(m), 20, 8)
    assert pc.fg.untyped_storage().data_ptr() == pc.env.untyped_storage().data_ptr()
    assert pc.fg.transpose(1, 2).stride(2) == 1
    torch.manual_seed(0)
    net = PointTrackNet().eval()
    with torch.no_grad():
        a = net(pc.fg, pc.env, pc.box)
        b = net(pc.fg.contiguous(), pc.env.contiguous(), pc.box)
    torch.testing.assert_close(a, b, atol=1e-6, rtol=0)


def test_counts_and_centres_of_boxes_over_255_pixels():
    """Row / column sums are taken in uint8 below 256 pixels and widened above: a mask with
    a 300 x 280 box and one with a 20 x 300 box give numpy's counts and centres."""
    H, W = 320, 330
    yy, xx = np.mgrid[:H, :W]
    m = np.zeros((3, H, W), bool)
    m[0] = ((yy - 160) ** 2 / 150 ** 2 + (xx - 150) ** 2 / 140 ** 2) < 1
    m[1, 10:30, 5:305] = (xx[10:30, 5:305] % 3) > 0
    m[2, 200:210, 300:320] = True
    pc = build_point_clouds(torch.zeros((H, W, 3), dtype=torch.uint8), torch.from_numpy(m), torch.tensor([1, 1, 2]),
                            PointCloudConfig(n_fg=8, n_env=8), torch.Generator().manual_seed(0))
    for i in range(3):
        ys, xs = np.nonzero(m[i])
        assert pc.fg_count[i] == len(ys)
        np.testing.assert_allclose(pc.centres[i].numpy(), [ys.mean(), xs.mean()], rtol=0, atol=1e-9)
