"""Converter: synthetic checkpoints in the published layouts (built here by an explicit
inverse mapping of motskit's own state dict), converted, loaded, outputs compared."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from motskit.cli.main import main
from motskit.models.solov2 import SOLOv2, load_segmenter, preset
from motskit.models.solov2.convert import convert_state
from motskit.models.solov2.checkpoint import save_segmenter

sys.path.insert(0, str(Path(__file__).parent))
from solov2_model_helpers import randomised, tiny_config  # noqa: E402


def to_mmdet(sd: dict) -> dict:
    out = {}
    for k, v in sd.items():
        k2 = re.sub(r"^neck\.(lateral_convs|fpn_convs)\.(\d)\.", r"neck.\1.\2.conv.", k)
        k2 = k2.replace("head.kernel_convs.", "mask_head.kernel_convs.") if k2.startswith("head.") else k2
        k2 = re.sub(r"^head\.cate_convs\.", "mask_head.cls_convs.", k2)
        k2 = re.sub(r"^head\.kernel_pred\.", "mask_head.conv_kernel.", k2)
        k2 = re.sub(r"^head\.cate_pred\.", "mask_head.conv_cls.", k2)
        k2 = re.sub(r"^mask_feat\.", "mask_head.mask_feature_head.", k2)
        out[k2] = v.clone()
    return out


def to_solo(sd: dict) -> dict:
    out = {}
    for k, v in sd.items():
        k2 = re.sub(r"^neck\.(lateral_convs|fpn_convs)\.(\d)\.", r"neck.\1.\2.conv.", k)
        k2 = re.sub(r"^head\.kernel_convs\.", "bbox_head.kernel_convs.", k2)
        k2 = re.sub(r"^head\.cate_convs\.", "bbox_head.cate_convs.", k2)
        k2 = re.sub(r"^head\.kernel_pred\.", "bbox_head.solo_kernel.", k2)
        k2 = re.sub(r"^head\.cate_pred\.", "bbox_head.solo_cate.", k2)
        k2 = re.sub(r"^mask_feat\.conv_pred\.", "mask_feat_head.conv_pred.0.", k2)
        k2 = re.sub(r"^mask_feat\.", "mask_feat_head.", k2)
        out[k2] = v.clone()
    return out


def to_adelaidet(sd: dict, cfg) -> dict:
    out = {}
    for k, v in sd.items():
        if k.endswith("num_batches_tracked"):
            continue  # detectron2 FrozenBatchNorm has no counter
        m = re.match(r"backbone\.layer(\d)\.(\d+)\.(.*)$", k)
        if m:
            rest = m.group(3)
            rest = re.sub(r"^bn(\d)\.", r"conv\1.norm.", rest)
            rest = rest.replace("downsample.0.", "shortcut.").replace("downsample.1.", "shortcut.norm.")
            k2 = f"backbone.bottom_up.res{int(m.group(1)) + 1}.{m.group(2)}.{rest}"
        elif k.startswith("backbone.conv1."):
            k2 = "backbone.bottom_up.stem.conv1.weight"
        elif k.startswith("backbone.bn1."):
            k2 = "backbone.bottom_up.stem.conv1.norm." + k.split(".")[-1]
        elif m := re.match(r"neck\.(lateral_convs|fpn_convs)\.(\d)\.(\w+)$", k):
            kind = "lateral" if m.group(1) == "lateral_convs" else "output"
            k2 = f"backbone.fpn_{kind}{int(m.group(2)) + 2}.{m.group(3)}"
        elif m := re.match(r"head\.(kernel|cate)_convs\.(\d+)\.(conv|gn)\.(\w+)$", k):
            idx = 3 * int(m.group(2)) + (0 if m.group(3) == "conv" else 1)
            k2 = f"ins_head.{m.group(1)}_tower.{idx}.{m.group(4)}"
        elif m := re.match(r"head\.(kernel|cate)_pred\.(\w+)$", k):
            k2 = f"ins_head.{m.group(1)}_pred.{m.group(2)}"
        elif m := re.match(r"mask_feat\.(.*)\.(conv|gn)\.(\w+)$", k):
            k2 = f"mask_head.{m.group(1)}.{0 if m.group(2) == 'conv' else 1}.{m.group(3)}"
        else:
            raise AssertionError(f"test inverse mapping misses {k}")
        out[k2] = v.clone()
    out["pixel_mean"] = torch.tensor(cfg.pixel_mean).view(3, 1, 1)
    out["pixel_std"] = torch.tensor(cfg.pixel_std).view(3, 1, 1)
    return out


def _image(seed=0, h=64, w=128):
    return np.random.default_rng(seed).integers(0, 256, (h, w, 3), dtype=np.uint8)


def _assert_same_outputs(a: SOLOv2, b: SOLOv2, img):
    xa, _ = a.preprocess(img, size=(64, 128))
    xb, _ = b.preprocess(img, size=(64, 128))
    with torch.no_grad():
        oa, ob = a(xa), b(xb)
    for ta, tb in zip(oa.cate_preds + oa.kernel_preds + [oa.mask_feats],
                      ob.cate_preds + ob.kernel_preds + [ob.mask_feats]):
        torch.testing.assert_close(ta, tb, rtol=1e-4, atol=1e-5)


def test_published_key_names_and_shapes_r50():
    """Spec 5 example shapes for R50 (standard): kernel tower 0 [512, 258, 3, 3], mask level 3
    conv0 [128, 258, 3, 3], conv_kernel [E=256, 512, 3, 3], conv_cls [80, 512, 3, 3]."""
    sd = to_mmdet(SOLOv2(preset("r50", num_classes=80, label_map={0: 2})).state_dict())
    assert tuple(sd["mask_head.kernel_convs.0.conv.weight"].shape) == (512, 258, 3, 3)
    assert tuple(sd["mask_head.cls_convs.0.conv.weight"].shape) == (512, 256, 3, 3)
    assert tuple(sd["mask_head.mask_feature_head.convs_all_levels.3.conv0.conv.weight"].shape) == (128, 258, 3, 3)
    assert tuple(sd["mask_head.conv_kernel.weight"].shape) == (256, 512, 3, 3)
    assert tuple(sd["mask_head.conv_cls.weight"].shape) == (80, 512, 3, 3)
    assert tuple(sd["mask_head.mask_feature_head.conv_pred.conv.weight"].shape) == (256, 128, 1, 1)
    assert "mask_head.kernel_convs.3.gn.bias" in sd and "mask_head.kernel_convs.0.conv.bias" not in sd
    assert "backbone.layer4.2.conv3.weight" in sd and "neck.fpn_convs.3.conv.bias" in sd
    # the standard variant is recognised from its towers (4 x 512): standard ranges and scale
    c = convert_state(sd, "mmdet").config
    assert (c.backbone, c.tower_convs, c.tower_width, c.kernel_channels) == ("resnet50", 4, 512, 256)
    assert c.scale_ranges[0] == (1, 96) and c.test_scale == (1333, 800)
    assert c.label_map == {0: 2, 2: 1, 5: 1, 7: 1}


@pytest.mark.parametrize("fmt", ["mmdet", "solo", "adelaidet"])
def test_convert_roundtrip_outputs_equal(tmp_path, fmt):
    if fmt == "adelaidet":
        cfg = tiny_config(backbone="resnet50", num_classes=80, label_map={0: 2, 2: 1, 5: 1, 7: 1},
                          input_format="BGR", pixel_mean=(103.53, 116.28, 123.675),
                          pixel_std=(1.0, 1.0, 1.0), stride_in_1x1=True)
        src = randomised(cfg)
        published = {"model": to_adelaidet(src.state_dict(), cfg), "__author__": "test"}
    else:
        cfg = tiny_config(num_classes=80, label_map={0: 2, 2: 1, 5: 1, 7: 1})
        src = randomised(cfg)
        sd = (to_mmdet if fmt == "mmdet" else to_solo)(src.state_dict())
        published = {"state_dict": sd, "meta": {"mmdet_version": "2.25.0", "epoch": 36}}
    n_src = len(published["model" if fmt == "adelaidet" else "state_dict"])
    path = tmp_path / f"{fmt}.pth"
    torch.save(published, path)
    out = tmp_path / "converted.pth"
    assert main(["convert", "--from", fmt, str(path), "--out", str(out)]) == 0
    model = load_segmenter(out, "cpu")
    c = model.config
    assert (c.backbone, c.backbone_width, c.fpn_channels, c.tower_convs, c.tower_width) == (
        cfg.backbone, 16, 32, 2, 32)
    assert c.num_classes == 80 and c.label_map == {0: 2, 2: 1, 5: 1, 7: 1}
    assert c.input_format == cfg.input_format and c.stride_in_1x1 == cfg.stride_in_1x1
    n_model = sum(1 for k in model.state_dict() if not k.endswith("num_batches_tracked"))
    n_used = n_src - (2 if fmt == "adelaidet" else sum(k.endswith("num_batches_tracked")
                                                       for k in published["state_dict"]))
    assert n_used == n_model
    _assert_same_outputs(src, model, _image())


def _mmdet_sd():
    return to_mmdet(randomised(tiny_config()).state_dict())


def test_strict_missing_tensor():
    sd = _mmdet_sd()
    del sd["mask_head.cls_convs.1.gn.weight"]
    with pytest.raises(ValueError, match=r"not filled: \['head.cate_convs.1.gn.weight'\]"):
        convert_state(sd, "mmdet")


def test_strict_unknown_tensor():
    sd = _mmdet_sd()
    sd["mask_head.extra_conv.weight"] = torch.zeros(3)
    with pytest.raises(ValueError, match="not used by a mmdet SOLOv2 layout.*extra_conv"):
        convert_state(sd, "mmdet")


def test_strict_wrong_format_names():
    with pytest.raises(ValueError, match="not used by a solo SOLOv2 layout"):
        convert_state(_mmdet_sd(), "solo")


def test_strict_shape_mismatch():
    sd = _mmdet_sd()
    sd["mask_head.kernel_convs.1.conv.weight"] = torch.zeros(32, 16, 3, 3)
    with pytest.raises(ValueError, match=r"shape mismatch.*head.kernel_convs.1.conv.weight: checkpoint \(32, 16, 3, 3\)"):
        convert_state(sd, "mmdet")


def test_dcn_unsupported():
    sd = _mmdet_sd()
    sd["mask_head.kernel_convs.1.conv.conv_offset.weight"] = torch.zeros(18, 32, 3, 3)
    with pytest.raises(ValueError, match="deformable convolution .DCN. layers are not supported"):
        convert_state(sd, "mmdet")


def test_cli_convert_errors(tmp_path, capsys):
    assert main(["convert", "--from", "mmdet", str(tmp_path / "nope.pth"), "--out", str(tmp_path / "o.pth")]) == 1
    bad = tmp_path / "bad.pth"
    torch.save({"state_dict": {"foo.weight": torch.zeros(1)}}, bad)
    assert main(["convert", "--from", "mmdet", str(bad), "--out", str(tmp_path / "o.pth")]) == 1
    err = capsys.readouterr().err
    assert "bad.pth" in err and "foo.weight" in err
    assert not (tmp_path / "o.pth").exists()


def test_load_segmenter_rejects_published(tmp_path):
    p = tmp_path / "pub.pth"
    torch.save({"state_dict": _mmdet_sd()}, p)
    with pytest.raises(ValueError, match="not a motskit SOLOv2 checkpoint"):
        load_segmenter(p)
    m = randomised(tiny_config())
    save_segmenter(m, tmp_path / "ok.pth")
    _assert_same_outputs(m, load_segmenter(tmp_path / "ok.pth"), _image(1))
