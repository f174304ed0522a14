"""The fast post-processing (`decode_single`: chunked candidate maps, no copies of the
candidates the area filter drops, same-label Matrix NMS products, chunked or windowed final
upsampling) gives bit-identical masks, scores and labels to the plain reference
(`decode_single_reference`: the spec's steps as mmdetection writes them, full-frame
upsampling), on network-like outputs with many candidates and on edge cases."""

from __future__ import annotations

import dataclasses

import pytest
import torch
import torch.nn.functional as F

import motskit.models.solov2.postprocess as pp
from motskit.models.solov2 import SOLOv2Config
from motskit.models.solov2.config import coco_head
from motskit.models.solov2.matrix_nms import _same_label_intersections

S = (40, 36, 24, 16, 12)
KITTI = {"ori_shape": (375, 1242), "img_shape": (232, 768), "pad_shape": (256, 768)}  # light scale
SMALL = {"ori_shape": (120, 200), "img_shape": (61, 102), "pad_shape": (64, 128)}


def _outputs(meta, num_classes=2, e=16, seed=0, bias=2.0, smooth=True):
    """Random head outputs: category logits around `bias` (most local maxima pass the score
    threshold), random kernels, smooth random mask features at 1/4 of pad_shape (masks of many
    sizes, many values near the mask threshold)."""
    g = torch.Generator().manual_seed(seed)
    ph, pw = meta["pad_shape"]
    cates = [bias + 0.5 * torch.randn((num_classes, s, s), generator=g) for s in S]
    kernels = [torch.randn((e, s, s), generator=g) for s in S]
    mf = torch.randn((e, ph // 16, pw // 16), generator=g)
    if smooth:
        mf = F.interpolate(mf[None], size=(ph // 4, pw // 4), mode="bilinear", align_corners=False)[0]
    else:
        mf = torch.randn((e, ph // 4, pw // 4), generator=g)
    return cates, kernels, mf


def _cfg(**kw):
    return dataclasses.replace(SOLOv2Config(), kernel_channels=32, **kw)


def _assert_same(got, ref):
    (gm, gs, gl), (rm, rs, rl) = got, ref
    assert gm.shape == rm.shape and gm.dtype == torch.bool
    assert torch.equal(gl, rl)
    assert torch.equal(gs, rs), f"max score diff {float((gs - rs).abs().max())}"
    assert torch.equal(gm, rm), f"{int((gm != rm).sum())} pixels differ"


@pytest.mark.parametrize("seed,smooth", [(0, True), (1, False)])
def test_fast_equals_reference_kitti_worst_case(seed, smooth):
    """KITTI frame at the light scale, hundreds of candidates, nms_pre and max_per_img reached."""
    cates, kernels, mf = _outputs(KITTI, seed=seed, smooth=smooth)
    args = ([c for c in cates], [k for k in kernels], mf, KITTI, _cfg(nms_pre=200, max_per_img=40))
    ref = pp.decode_single_reference(*args)
    assert len(ref[1]) == 40
    _assert_same(pp.decode_single(*args), ref)


@pytest.mark.parametrize("cfg", [
    _cfg(), _cfg(kernel="linear"), _cfg(mask_thr=0.3, score_thr=0.5), _cfg(nms_pre=0, max_per_img=0),
    _cfg(update_thr=0.6), coco_head(_cfg()),
], ids=["default", "linear", "thresholds", "no-caps", "few-left", "coco-head"])
def test_fast_equals_reference_configs(cfg):
    cates, kernels, mf = _outputs(SMALL, num_classes=cfg.num_classes, seed=3, bias=-2.6)  # a few hundred candidates
    args = (cates, kernels, mf, SMALL, cfg)
    _assert_same(pp.decode_single(*args), pp.decode_single_reference(*args))
    _assert_same(pp.decode_single(*args, min_score=0.7), pp.decode_single_reference(*args, min_score=0.7))


def test_fast_equals_reference_empty_cases():
    cates, kernels, mf = _outputs(SMALL, seed=4, bias=-10.0)  # nothing above the score threshold
    for args in [(cates, kernels, mf, SMALL, _cfg()),
                 (*_outputs(SMALL, seed=5)[:2], torch.zeros_like(mf), SMALL, _cfg())]:  # sigmoid(0) = 0.5: every mask empty
        got, ref = pp.decode_single(*args), pp.decode_single_reference(*args)
        assert got[0].shape == ref[0].shape == (0, 120, 200)
        assert len(got[1]) == len(ref[1]) == 0


@pytest.mark.parametrize("chunk", [1, 7, 64])
def test_candidate_masks_equal_conv_reference(chunk):
    """Chunked sigmoid, areas and maskness sums equal the reference's, bit for bit."""
    g = torch.Generator().manual_seed(6)
    mf = torch.randn((16, 64, 192), generator=g)
    kern = torch.randn((150, 16), generator=g)
    soft, binary, area, msum = pp._candidate_masks(mf, kern, 0.5, chunk)
    ref = F.conv2d(mf[None], kern[:, :, None, None])[0].sigmoid().flatten(1)
    rb = ref > 0.5
    assert torch.equal(soft, ref) and torch.equal(binary, rb)
    assert torch.equal(area, rb.sum(1).float())
    assert torch.equal(msum, (ref * rb).sum(1))


def test_candidate_masks_bfloat16_areas_exact():
    """In bfloat16 an area above 256 is not representable: areas are counted as integers and
    returned in float32, as the reference's `.sum(1).float()` does."""
    g = torch.Generator().manual_seed(9)
    mf = torch.randn((16, 32, 96), generator=g).bfloat16()
    kern = torch.randn((40, 16), generator=g).bfloat16()
    soft, binary, area, msum = pp._candidate_masks(mf, kern, 0.5, chunk=16)
    ref = F.conv2d(mf[None], kern[:, :, None, None])[0].sigmoid().flatten(1)
    rb = ref > 0.5
    assert area.dtype == torch.float32 and torch.equal(area, rb.sum(1).float()) and float(area.max()) > 256
    assert torch.equal(soft, ref) and torch.equal(msum, (ref * rb).sum(1))


def test_same_label_intersections_equal_full_product():
    g = torch.Generator().manual_seed(7)
    flat = (torch.rand((60, 500), generator=g) > 0.6).float()
    labels = torch.randint(1, 4, (60,), generator=g)
    full = flat @ flat.T
    same = labels[:, None] == labels[None, :]
    got = _same_label_intersections(flat, labels)
    assert torch.equal(got[same], full[same]) and bool((got[~same] == 0).all())
    assert torch.equal(_same_label_intersections(flat, torch.ones(60, dtype=torch.long)), full)


@pytest.mark.parametrize("meta", [KITTI, SMALL, {"ori_shape": (375, 1242), "img_shape": (402, 1333),
                                                  "pad_shape": (416, 1344)}], ids=["light", "small", "standard"])
def test_full_frame_chunks_equal_reference(meta):
    ph, pw = meta["pad_shape"]
    soft = torch.rand((10, ph // 4, pw // 4), generator=torch.Generator().manual_seed(8))
    ref = pp._upsample_masks(soft, meta) > 0.5
    for chunk in (1, 3, 16):
        assert torch.equal(pp._binary_masks_full(soft, meta, 0.5, chunk=chunk), ref)
