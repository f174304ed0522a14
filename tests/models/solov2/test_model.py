"""SOLOv2 network: shapes, spec numbers, backbone, preprocessing, presets, predict."""

from __future__ import annotations

import dataclasses
import math
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import torchvision

from motskit.config import load, to_dict
from motskit.data.containers import Detections
from motskit.models.backbones import FPN, ResNetBackbone
from motskit.models.solov2 import SOLOv2, SOLOv2Config, preset
from motskit.models.solov2.layers import coord_feat
from motskit.models.solov2.model import keep_ratio_size

sys.path.insert(0, str(Path(__file__).parent))
from solov2_model_helpers import randomised, tiny_config  # noqa: E402

REPO = Path(__file__).resolve().parents[3]


def test_forward_shapes_batch2():
    cfg = tiny_config(num_classes=3, label_map={0: 1, 1: 2})
    out = SOLOv2(cfg).eval()(torch.randn(2, 3, 64, 128))
    assert [tuple(c.shape) for c in out.cate_preds] == [(2, 3, s, s) for s in (40, 36, 24, 16, 12)]
    assert [tuple(k.shape) for k in out.kernel_preds] == [(2, 32, s, s) for s in (40, 36, 24, 16, 12)]
    assert tuple(out.mask_feats.shape) == (2, 32, 16, 32)
    with pytest.raises(ValueError, match="divisible by 32"):
        SOLOv2(cfg)(torch.randn(1, 3, 60, 128))


def test_backbone_and_fpn_strides():
    bb = ResNetBackbone("resnet50", base_width=8, frozen_stages=-1)
    feats = bb(torch.randn(1, 3, 64, 96))
    assert [tuple(f.shape) for f in feats] == [(1, 32, 16, 24), (1, 64, 8, 12), (1, 128, 4, 6), (1, 256, 2, 3)]
    outs = FPN(bb.out_channels, 16)(feats)
    assert [tuple(o.shape[-2:]) for o in outs] == [(16, 24), (8, 12), (4, 6), (2, 3), (1, 2)]
    # P6 is the stride-2 subsample (1x1 max-pool) of P5
    torch.testing.assert_close(outs[4], outs[3][:, :, ::2, ::2])


@pytest.mark.parametrize("name", ["resnet18", "resnet50"])
def test_backbone_loads_torchvision_state(name):
    """Same module names as torchvision (so IMAGENET weights load); no download here."""
    tv = getattr(torchvision.models, name)(weights=None)
    sd = {k: v for k, v in tv.state_dict().items() if not k.startswith("fc.")}
    bb = ResNetBackbone(name, frozen_stages=-1)
    bb.load_state_dict(sd, strict=True)
    x = torch.randn(1, 3, 64, 64)
    tv.eval(); bb.eval()
    with torch.no_grad():
        ref = tv.layer4(tv.layer3(tv.layer2(tv.layer1(tv.maxpool(tv.relu(tv.bn1(tv.conv1(x))))))))
        torch.testing.assert_close(bb(x)[3], ref)


def test_frozen_stages_and_norm_eval():
    bb = ResNetBackbone("resnet18", base_width=16, frozen_stages=1, norm_eval=True).train()
    assert not any(p.requires_grad for p in bb.conv1.parameters())
    assert not any(p.requires_grad for p in bb.layer1.parameters())
    assert all(p.requires_grad for p in bb.layer2.parameters())
    assert not any(m.training for m in bb.modules() if isinstance(m, torch.nn.BatchNorm2d))
    bb2 = ResNetBackbone("resnet18", base_width=16, frozen_stages=0, norm_eval=False).train()
    assert not bb2.bn1.training and bb2.layer1[0].bn1.training
    assert all(p.requires_grad for p in bb2.layer1.parameters())


def test_spec_numbers():
    c = SOLOv2Config()
    assert c.backbone == "resnet34" and c.grids == (40, 36, 24, 16, 12) and c.strides == (8, 8, 16, 32, 32)
    assert c.scale_ranges == ((1, 56), (28, 112), (56, 224), (112, 448), (224, 896))
    assert (c.tower_convs, c.tower_width, c.kernel_channels, c.mask_feat_width, c.sigma) == (2, 256, 128, 128, 0.2)
    assert (c.nms_pre, c.score_thr, c.mask_thr, c.update_thr, c.kernel, c.sigma_nms, c.max_per_img) == (
        500, 0.1, 0.5, 0.05, "gaussian", 2.0, 100)
    r50 = preset("r50")
    assert r50.scale_ranges[0] == (1, 96) and (r50.tower_convs, r50.tower_width, r50.kernel_channels) == (4, 512, 256)
    m = SOLOv2(preset("r34_light"))
    assert tuple(m.head.kernel_convs[0].conv.weight.shape) == (256, 258, 3, 3)
    assert tuple(m.head.cate_convs[0].conv.weight.shape) == (256, 256, 3, 3)
    assert tuple(m.mask_feat.convs_all_levels[3].conv0.conv.weight.shape) == (128, 258, 3, 3)
    assert len(m.mask_feat.convs_all_levels[3]) == 6  # 3 x (conv, upsample)
    assert tuple(m.mask_feat.conv_pred.conv.weight.shape) == (128, 128, 1, 1)
    # category bias prior 0.01
    assert torch.sigmoid(m.head.cate_pred.bias).allclose(torch.tensor(0.01))


@pytest.mark.parametrize("name", ["r18_light", "r34_light", "r50"])
def test_yaml_presets_match(name):
    assert to_dict(load(SOLOv2Config, REPO / "configs" / f"solov2_{name}.yaml")) == to_dict(preset(name))


def test_tiny_preset_size():
    n = sum(p.numel() for p in SOLOv2(preset("tiny")).parameters())
    assert n * 4 < 25e6


def test_coord_feat():
    c = coord_feat(torch.zeros(2, 5, 3, 4))
    assert c.shape == (2, 2, 3, 4)
    np.testing.assert_allclose(c[0, 0, 0].numpy(), [-1, -1 / 3, 1 / 3, 1], atol=1e-6)   # x along width
    np.testing.assert_allclose(c[1, 1, :, 2].numpy(), [-1, 0, 1], atol=1e-6)           # y along height


def test_keep_ratio_kitti():
    assert keep_ratio_size(375, 1242, (768, 448)) == (232, 768)
    assert keep_ratio_size(375, 1242, (1333, 800)) == (402, 1333)


def test_preprocess():
    cfg = tiny_config()
    m = SOLOv2(cfg)
    img = np.zeros((375, 1242, 3), np.uint8)
    img[..., 0] = 10   # B
    img[..., 2] = 200  # R
    batch, metas = m.preprocess([img, img[:100, :200]], "cpu")
    assert metas[0] == {"ori_shape": (375, 1242), "img_shape": (232, 768), "pad_shape": (384, 768)}
    assert metas[1]["img_shape"] == (384, 768)  # 100x200 scaled by min(768/200, 448/100)
    assert batch.shape == (2, 3, 384, 768)
    single, meta1 = m.preprocess(img)
    assert single.shape == (1, 3, 256, 768) and meta1[0]["pad_shape"] == (256, 768)
    # RGB order, ImageNet normalisation, zero padding
    r = (200 - 123.675) / 58.395
    b = (10 - 103.53) / 57.375
    assert batch[0, 0, 0, 0].item() == pytest.approx(r, rel=1e-5)
    assert batch[0, 2, 0, 0].item() == pytest.approx(b, rel=1e-5)
    assert batch[0, :, 232:].abs().max() == 0
    with pytest.raises(ValueError, match="uint8"):
        m.preprocess(img.astype(np.float32))


def _hot_model():
    """Random tiny model with the category bias raised so it fires everywhere."""
    m = randomised(tiny_config(test_scale=(128, 64)), seed=3)
    with torch.no_grad():
        m.head.cate_pred.bias.fill_(2.0)
        # Sharp masks: random kernels put soft values near mask_thr=0.5, where float noise
        # between batch sizes / thread counts / runtimes flips pixels (and Matrix NMS decays).
        m.head.kernel_pred.weight.mul_(30.0)
        m.head.kernel_pred.bias.mul_(30.0)
    return m


def test_predict_batch_equals_single_and_disjoint():
    m = _hot_model()
    rng = np.random.default_rng(0)
    imgs = [rng.integers(0, 256, (50, 100, 3), dtype=np.uint8) for _ in range(2)]
    both = m.predict(imgs)
    assert len(both) == 2
    # The network is batch-invariant up to float noise; exact detections are not compared,
    # since a pixel at exactly mask_thr after bilinear upsampling may flip with the batch size.
    batch, _ = m.preprocess(imgs)
    with torch.no_grad():
        out_b = m(batch)
        for k in range(2):
            out_1 = m(batch[k:k + 1])
            for a, b in zip([*out_b.cate_preds, *out_b.kernel_preds, out_b.mask_feats],
                            [*out_1.cate_preds, *out_1.kernel_preds, out_1.mask_feats]):
                torch.testing.assert_close(a[k:k + 1], b, rtol=1e-4, atol=1e-4)
    for img, det in zip(imgs, both):
        single = m.predict(img)[0]
        assert isinstance(det, Detections) and (det.height, det.width) == (50, 100)
        assert len(det) > 0 and abs(len(det) - len(single)) <= 1
        np.testing.assert_allclose(det.scores[:3], single.scores[:3], rtol=1e-4)
        assert set(det.classes.tolist()) <= {1, 2}
        assert (det.get_bitmaps().sum(0) <= 1).all()           # disjoint
        assert (np.diff(det.scores) <= 0).all()
        assert (det.ids == -1).all()
    raw = m.predict(imgs[0], disjoint=False)[0]
    assert len(raw) >= len(both[0])


def test_predict_deterministic():
    m = _hot_model()
    img = np.random.default_rng(5).integers(0, 256, (40, 80, 3), dtype=np.uint8)
    a, b = m.predict(img)[0], m.predict(img)[0]
    np.testing.assert_array_equal(a.get_bitmaps(), b.get_bitmaps())


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")
def test_predict_cuda_matches_cpu():
    m = _hot_model()
    img = np.random.default_rng(1).integers(0, 256, (50, 100, 3), dtype=np.uint8)
    cpu = m.predict(img)[0]
    gpu = m.to("cuda").predict(img, device="cuda")[0]
    np.testing.assert_array_equal(cpu.classes, gpu.classes)
    np.testing.assert_allclose(cpu.scores, gpu.scores, rtol=1e-3, atol=1e-4)
    assert math.isclose((cpu.get_bitmaps() != gpu.get_bitmaps()).mean(), 0, abs_tol=1e-3)


def test_predict_real_kitti_frames(real_data):
    """Real KITTI frames (1242x375 and 1224x370): masks come back at each frame's own size."""
    import cv2

    frames = [cv2.imread(str(real_data / "kitti_frames" / s / f)) for s, f in
              (("0001", "000010.png"), ("0016", "000002.png"))]
    m = _hot_model()
    m.config.test_scale = (768, 448)
    m.config.max_per_img = 5
    batch, metas = m.preprocess(frames)
    assert [mt["img_shape"] for mt in metas] == [(232, 768), (232, 768)]
    dets = m.predict(frames)
    assert [(d.height, d.width) for d in dets] == [(375, 1242), (370, 1224)]
    assert all(d.get_bitmaps().shape[1:] == (d.height, d.width) for d in dets)


def test_test_grids_used_in_eval_mode_only():
    # the head's weights do not depend on S: a model trained with `grids` and tested with
    # `test_grids` equals, in eval mode, a model built with grids=test_grids and the same weights
    small = (20, 18, 12, 8, 6)
    a = _hot_model()
    a_cfg = dataclasses.replace(a.config, test_grids=small)
    a2 = SOLOv2(a_cfg)
    a2.load_state_dict(a.state_dict())
    b = SOLOv2(dataclasses.replace(a.config, grids=small))
    b.load_state_dict(a.state_dict())
    a2.eval(); b.eval()
    x = torch.randn(1, 3, 64, 128)
    with torch.no_grad():
        oa, ob = a2(x), b(x)
        assert [c.shape[-1] for c in oa.cate_preds] == list(small)
        for u, v in zip([*oa.cate_preds, *oa.kernel_preds, oa.mask_feats], [*ob.cate_preds, *ob.kernel_preds, ob.mask_feats]):
            assert torch.equal(u, v)
        a2.train()
        assert [c.shape[-1] for c in a2(x).cate_preds] == [40, 36, 24, 16, 12]
    img = np.random.default_rng(1).integers(0, 256, (50, 100, 3), dtype=np.uint8)
    da, db = a2.predict(img)[0], b.predict(img)[0]
    assert len(da) > 0 and len(da) == len(db)
    assert np.array_equal(da.get_bitmaps(), db.get_bitmaps()) and np.allclose(da.scores, db.scores)
    with pytest.raises(ValueError, match="test_grids needs 5 levels"):
        dataclasses.replace(a.config, test_grids=(10, 10))
