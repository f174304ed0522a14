"""COCO mask AP on cases with known answers, and the eval-seg CLI."""

import math

import numpy as np
import pytest

from motskit.cli.main import main
from motskit.data.containers import Detections
from motskit.models.solov2.evaluate import coco_mask_ap


def frame(boxes, classes, scores=None, h=50, w=80):
    m = np.zeros((len(boxes), h, w), bool)
    for k, (y0, y1, x0, x1) in enumerate(boxes):
        m[k, y0:y1, x0:x1] = True
    return Detections.from_bitmaps(m, classes, scores=scores)


GT = [frame([(0, 10, 0, 10), (20, 40, 30, 60)], [1, 2]),
      frame([(5, 25, 5, 25), (30, 45, 50, 70)], [1, 1])]


def test_perfect_predictions_ap_one():
    r = coco_mask_ap(GT, [frame([(0, 10, 0, 10), (20, 40, 30, 60)], [1, 2], [0.9, 0.8]),
                          frame([(5, 25, 5, 25), (30, 45, 50, 70)], [1, 1], [0.7, 0.6])])
    assert r["AP"] == pytest.approx(1.0) and r["AP50"] == pytest.approx(1.0) and r["AP75"] == pytest.approx(1.0)
    assert r["gt_instances"] == 4 and r["detections"] == 4


def test_half_missing_known_value():
    # Each class keeps half of its objects -> precision 1 up to recall 0.5, nothing after:
    # 51 of COCO's 101 recall points (0, 0.01, ..., 0.50) have precision 1 -> AP = 51/101.
    gt = [frame([(0, 10, 0, 10), (20, 40, 30, 60)], [1, 2]),
          frame([(5, 25, 5, 25), (30, 45, 50, 70)], [1, 2])]
    pred = [frame([(0, 10, 0, 10)], [1], [0.9]), frame([(30, 45, 50, 70)], [2], [0.5])]
    r = coco_mask_ap(gt, pred)
    assert r["AP50"] == pytest.approx(51 / 101) and r["AP"] == pytest.approx(51 / 101)
    assert r["AP50_per_class"] == pytest.approx({"car": 51 / 101, "pedestrian": 51 / 101})


def test_iou_between_thresholds_and_ignore_regions():
    # Pred covers rows 0..13 of a 0..19 x 0..9 GT: IoU 0.7 -> counted at 0.5, missed at 0.75.
    gt = [frame([(0, 20, 0, 10)], [1])]
    r = coco_mask_ap(gt, [frame([(0, 14, 0, 10)], [1], [0.9])])
    assert r["AP50"] == pytest.approx(1.0) and r["AP75"] == pytest.approx(0.0)
    # A detection inside an ignore region (class 10) is no false positive.
    gt_ign = [frame([(0, 20, 0, 10), (30, 50, 60, 80)], [1, 10])]
    pred = [frame([(0, 20, 0, 10), (32, 48, 62, 78)], [1, 1], [0.5, 0.9])]
    assert coco_mask_ap(gt_ign, pred)["AP50"] == pytest.approx(1.0)
    # the same false positive without the ignore region ranks first: precision 0.5 at recall 1
    assert coco_mask_ap(gt, pred)["AP50"] == pytest.approx(0.5)
    # nothing predicted -> 0; nothing to find -> NaN
    assert coco_mask_ap(gt, [Detections.empty(50, 80)])["AP50"] == 0.0
    assert math.isnan(coco_mask_ap([Detections.empty(50, 80)], [Detections.empty(50, 80)])["AP50"])


def test_eval_seg_cli_last_line(toy_kitti, tmp_path, capsys):
    import torch

    from motskit.models.solov2.checkpoint import save_segmenter
    from motskit.models.solov2.config import preset
    from motskit.models.solov2.model import SOLOv2

    torch.manual_seed(0)
    root = toy_kitti(seqs={"0000": 2, "0001": 2}, splits={"train": ["0000"], "val": ["0001"]})
    ck = save_segmenter(SOLOv2(preset("tiny", test_scale=(96, 64))), tmp_path / "m.pt")
    rc = main(["eval-seg", "--weights", str(ck), "--data", str(root), "--split", "val",
               "--json", str(tmp_path / "r.json")])
    lines = capsys.readouterr().out.strip().splitlines()
    assert rc == 0
    assert lines[-1].startswith("AP50: ")
    v = float(lines[-1].split(": ")[1])
    assert 0.0 <= v <= 1.0
    assert "frames: 2  gt instances: 4" in lines[0]
    assert main(["eval-seg", "--weights", str(ck), "--data", str(root), "--split", "nosuch"]) == 1


def test_bundled_synth_checkpoint():
    """The committed checkpoint: small, loads strictly, carries its recipe's config, and
    runs on a frame of the size it was trained for."""
    from pathlib import Path

    import torch

    import motskit
    from motskit.models.solov2.checkpoint import load_segmenter

    path = Path(motskit.__file__).parent / "weights" / "solov2_tiny_synth.pt"
    assert path.is_file()
    assert path.stat().st_size <= 25 * 2**20
    ck = torch.load(path, map_location="cpu", weights_only=True)
    assert ck["classes"] == ["car", "pedestrian"] and ck["motskit_version"] == motskit.__version__
    model = load_segmenter(path)
    # the recipe's model config (configs/train_seg_synth.yaml): tested on whole 960x288
    # frames with the grids scaled x1.5 (test_grids), trained on grids 40..12
    from motskit.config import load, to_dict
    from motskit.models.solov2.train import TrainSegConfig, model_config

    recipe = Path(__file__).resolve().parents[3] / "configs" / "train_seg_synth.yaml"
    assert to_dict(model.config) == to_dict(model_config(load(TrainSegConfig, recipe)))
    assert model.config.test_scale == (960, 288) and model.config.test_grids == (60, 54, 36, 24, 18)
    assert model.head.grids == (40, 36, 24, 16, 12) and model.head.test_grids == (60, 54, 36, 24, 18)
    dets = model.predict(np.zeros((288, 960, 3), np.uint8))
    assert len(dets) == 1 and (dets[0].height, dets[0].width) == (288, 960)
