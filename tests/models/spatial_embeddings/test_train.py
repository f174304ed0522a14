"""`motskit train seg --model spatial-embeddings` on a tiny KITTI MOTS layout, on the CPU:
checkpoints, metrics, resume identical to an uninterrupted run, the CLI."""

import csv

import pytest
import torch

from motskit.cli.main import main
from motskit.models import load_segmenter
from motskit.models.solov2.transforms import AugmentConfig
from motskit.models.spatial_embeddings.train import SETrainConfig, train
from tests.models.solov2.conftest import write_toy_kitti


def tiny(**kw):
    base = dict(augment=AugmentConfig(short_sizes=(48,), max_long=72), batch_size=2, epochs=2, lr=1e-3,
                warmup_iters=1, log_every=1, seed=2, lr_schedule="step", lr_steps=(1,))
    base.update(kw)
    return SETrainConfig(**base)


def test_train_resume_identical_and_loadable(tmp_path):
    torch.set_num_threads(1)
    root = write_toy_kitti(tmp_path / "toy", {"0000": 4, "0001": 2}, (64, 96), 0,
                           {"train": ["0000"], "val": ["0001"]})
    full = train(tiny(), root, tmp_path / "full", progress=False)
    assert full["iterations"] == 4 and full["epochs"] == 2
    rows = list(csv.DictReader(open(tmp_path / "full" / "metrics.csv")))
    assert [int(r["iteration"]) for r in rows] == [1, 2, 3, 4]
    assert all(float(r["instance"]) > 0 and float(r["seed"]) > 0 for r in rows)
    seg = load_segmenter(full["checkpoint"])
    assert seg.kind == "spatial_embeddings" and seg.classes == ("car", "pedestrian") and seg.config.pad_to is None
    train(tiny(epochs=1), root, tmp_path / "part", progress=False)
    res = train(tiny(), root, tmp_path / "part", resume=True, progress=False)
    assert res["iterations"] == 4
    a = torch.load(tmp_path / "full" / "model_final.pt", weights_only=True)["model"]
    b = torch.load(tmp_path / "part" / "model_final.pt", weights_only=True)["model"]
    for k in a:
        assert torch.equal(a[k], b[k]), k
    with pytest.raises(ValueError, match="another training config"):
        train(tiny(lr=0.5), root, tmp_path / "part", resume=True, progress=False)


def test_cli_train_seg_spatial_embeddings(tmp_path, capsys):
    torch.set_num_threads(1)
    root = write_toy_kitti(tmp_path / "toy", {"0000": 2}, (64, 96), 1, {"train": ["0000"]})
    cfg = tmp_path / "se.yaml"
    cfg.write_text("augment: {short_sizes: [48], max_long: 72}\nbatch_size: 2\nepochs: 1\nwarmup_iters: 1\n"
                   "model: {classes: [car, pedestrian], pad_to: null}\n")
    assert main(["train", "seg", "--model", "spatial-embeddings", "--data", str(root), "--config", str(cfg),
                 "--out", str(tmp_path / "run"), "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "trained 1 epochs, 1 iterations" in out and (tmp_path / "run" / "model_final.pt").is_file()
