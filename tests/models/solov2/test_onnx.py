"""ONNX export: onnxruntime matches torch, and the same post-processing gives the same
detections on the ONNX outputs."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import torch

from motskit.cli.main import main
from motskit.models.solov2.checkpoint import save_segmenter
from motskit.models.solov2.export import ONNXSegmenter, export_onnx

sys.path.insert(0, str(Path(__file__).parent))
from solov2_model_helpers import randomised, tiny_config  # noqa: E402


def _model():
    m = randomised(tiny_config(test_scale=(128, 64)), seed=4)
    with torch.no_grad():
        m.head.cate_pred.bias.fill_(2.0)   # fire, so there are detections to compare
        # Sharp masks: random kernels put soft values near mask_thr=0.5, where float noise
        # between batch sizes / thread counts / runtimes flips pixels (and Matrix NMS decays).
        m.head.kernel_pred.weight.mul_(30.0)
        m.head.kernel_pred.bias.mul_(30.0)
    return m


def test_onnx_matches_torch(tmp_path):
    m = _model()
    path = export_onnx(m, tmp_path / "m.onnx", 64, 128)
    seg = ONNXSegmenter(path)
    assert seg.config == m.config and seg.input_hw == (64, 128)
    x = torch.randn(2, 3, 64, 128, generator=torch.Generator().manual_seed(0))  # batch 2 (dynamic)
    with torch.no_grad():
        ref = m(x)
    got = seg(x)
    for a, b in zip([*ref.cate_preds, *ref.kernel_preds, ref.mask_feats],
                    [*got.cate_preds, *got.kernel_preds, got.mask_feats]):
        assert a.shape == b.shape
        torch.testing.assert_close(b, a, rtol=1e-3, atol=1e-4)

    imgs = [np.random.default_rng(s).integers(0, 256, (50, 100, 3), dtype=np.uint8) for s in (1, 2)]
    want, have = m.predict(imgs), seg.predict(imgs)
    assert sum(len(d) for d in want) > 0
    for a, b in zip(want, have):
        np.testing.assert_array_equal(a.classes, b.classes)
        np.testing.assert_allclose(a.scores, b.scores, rtol=1e-3, atol=1e-4)
        diff = (a.get_bitmaps() != b.get_bitmaps()).mean()
        assert diff < 1e-3


def test_cli_export(tmp_path, capsys):
    ckpt = save_segmenter(_model(), tmp_path / "seg.pth")
    out = tmp_path / "seg.onnx"
    assert main(["export", "onnx", "--weights", str(ckpt), "--out", str(out), "--image-size", "100x50"]) == 0
    assert ONNXSegmenter(out).input_hw == (64, 128)
    assert "max |onnxruntime - torch|" in capsys.readouterr().out
    assert main(["export", "onnx", "--weights", str(tmp_path / "none.pth"), "--out", str(out)]) == 1
