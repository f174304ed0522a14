"""Training loop: checkpoints, metrics log, run record, schedule, resume determinism, CLI."""

import csv
import json

import pytest
import torch

from motskit.cli.main import main
from motskit.models.solov2.checkpoint import load_segmenter
from motskit.models.solov2.train import TrainSegConfig, lr_factor, train
from motskit.models.solov2.transforms import AugmentConfig


def tiny_cfg(**kw):
    base = dict(model_preset="tiny", model={"test_scale": [96, 64]},
                augment=AugmentConfig(short_sizes=(64, 96), max_long=144), batch_size=2, epochs=2,
                lr=0.01, warmup_iters=2, lr_steps=(1,), log_every=1, seed=3)
    base.update(kw)
    return TrainSegConfig(**base)


def test_lr_schedule():
    cfg = TrainSegConfig(lr=0.1, warmup_iters=10, warmup_ratio=0.01, lr_steps=(2, 3), lr_gamma=0.1)
    assert lr_factor(0, 100, cfg) == pytest.approx(0.01)
    assert lr_factor(5, 100, cfg) == pytest.approx(0.01 + 0.99 * 0.5)
    assert lr_factor(10, 100, cfg) == pytest.approx(1.0)
    assert lr_factor(199, 100, cfg) == pytest.approx(1.0)
    assert lr_factor(200, 100, cfg) == pytest.approx(0.1)
    assert lr_factor(300, 100, cfg) == pytest.approx(0.01)


def test_train_writes_checkpoints_and_resumes_identically(toy_kitti, tmp_path):
    torch.set_num_threads(1)
    root = toy_kitti(seqs={"0000": 4, "0001": 2}, splits={"train": ["0000"], "val": ["0001"]})
    full = train(tiny_cfg(), root, tmp_path / "full", progress=False)
    assert full["iterations"] == 4 and full["epochs"] == 2
    ck = torch.load(full["checkpoint"], weights_only=True)
    assert ck["classes"] == ["car", "pedestrian"] and ck["motskit_version"]
    assert ck["config"]["backbone_width"] == 16
    model = load_segmenter(full["checkpoint"])
    assert model.config.test_scale == (96, 64)
    rows = list(csv.DictReader(open(tmp_path / "full" / "metrics.csv")))
    assert [int(r["iteration"]) for r in rows] == [1, 2, 3, 4]
    # warmup over 2 iterations from 0.01 * lr, x0.1 after epoch 1 (2 iterations)
    assert [float(r["lr"]) for r in rows] == pytest.approx([0.00505, 0.001, 0.001, 0.001])
    assert all(float(r["num_pos"]) > 0 for r in rows)
    rec = json.loads((tmp_path / "full" / "run.json").read_text())
    assert rec["seed"] == 3 and rec["config"]["train"]["epochs"] == 2 and rec["frames"] == 4

    # one epoch, then resume for the second: same weights as the uninterrupted run
    train(tiny_cfg(epochs=1), root, tmp_path / "part", progress=False)
    res = train(tiny_cfg(), root, tmp_path / "part", resume=True, progress=False)
    assert res["iterations"] == 4
    a = torch.load(tmp_path / "full" / "model_final.pt", weights_only=True)["model"]
    b = torch.load(tmp_path / "part" / "model_final.pt", weights_only=True)["model"]
    assert a.keys() == b.keys()
    for k in a:
        assert torch.equal(a[k], b[k]), k
    rows = list(csv.DictReader(open(tmp_path / "part" / "metrics.csv")))
    assert [int(r["iteration"]) for r in rows] == [1, 2, 3, 4]
    with pytest.raises(ValueError, match="another training config"):
        train(tiny_cfg(lr=0.5), root, tmp_path / "part", resume=True, progress=False)


def test_train_seg_cli(toy_kitti, tmp_path, capsys):
    torch.set_num_threads(1)
    root = toy_kitti(seqs={"0000": 2, "0001": 2}, splits={"train": ["0000"], "val": ["0001"]})
    cfg = tmp_path / "r.yaml"
    cfg.write_text("model_preset: tiny\nmodel: {test_scale: [96, 64]}\n"
                   "augment: {short_sizes: [64], max_long: 96}\nbatch_size: 1\nepochs: 1\nwarmup_iters: 1\n")
    assert main(["train", "seg", "--data", str(root), "--config", str(cfg), "--out", str(tmp_path / "o"),
                 "--no-progress"]) == 0
    assert "trained 1 epochs, 2 iterations" in capsys.readouterr().out
    assert (tmp_path / "o" / "model_final.pt").exists() and (tmp_path / "o" / "checkpoint_last.pt").exists()
    cfg.write_text("nosuchkey: 1\n")
    assert main(["train", "seg", "--data", str(root), "--config", str(cfg), "--out", str(tmp_path / "o")]) == 1
    assert "unknown key(s) ['nosuchkey']" in capsys.readouterr().err


def test_max_minutes_stops_after_the_step_and_saves(toy_kitti, tmp_path):
    torch.set_num_threads(1)
    root = toy_kitti(seqs={"0000": 4}, splits={"train": ["0000"]})
    res = train(tiny_cfg(max_minutes=0.0, cpu_bf16=True), root, tmp_path / "t", progress=False)
    assert res["iterations"] == 1 and res["epochs"] == 1
    assert load_segmenter(res["checkpoint"]).config.backbone == "resnet18"
