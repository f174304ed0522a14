"""Training: checkpoints (weights, config, classes, version), metrics log, validation by
tracking, exact resume, the CLI, and DDP with two gloo processes."""

from __future__ import annotations

import csv
import json
import os
import socket
import subprocess
import sys

import numpy as np
import pytest
import torch
import yaml

import motskit
from motskit.cli.main import main as cli_main
from motskit.data.kitti_mots import KittiMOTSLayout
from motskit.models.pointtrack import load_embedder
from motskit.models.pointtrack.config import TrainConfig
from motskit.models.pointtrack.embedder import read_checkpoint
from motskit.app.validation import track_and_evaluate
from motskit.models.pointtrack.train import load_train_config, split_sequences
from motskit.models.pointtrack.train import train as _train


def train(*a, **kw):
    """The training loop with the application's validation by tracking (as `motskit train embed`)."""
    return _train(*a, validate=track_and_evaluate, **kw)

TINY = {"embedder": {"mode": "conditioned", "points": {"n_fg": 8, "n_env": 4}},
        "tracks_per_batch": 2, "steps_per_epoch": 2, "epochs": 2, "threads": 1, "min_area": 4}


def cfg(**kw):
    return load_train_config(None, {**TINY, **kw})


def test_split_uses_seqmaps(tiny_root):
    assert split_sequences(tiny_root, TrainConfig()) == (["0000"], ["0001"])
    with pytest.raises(ValueError, match="not found"):
        split_sequences(tiny_root, TrainConfig(train_sequences=("0042",)))


def test_train_checkpoint_log_and_exact_resume(tiny_root, tmp_path):
    full = train(tiny_root, tmp_path / "full", cfg(), progress=False, log=lambda *a: None)
    assert full["epochs"] == 2
    part = tmp_path / "part"
    train(tiny_root, part, cfg(epochs=1), progress=False, log=lambda *a: None)
    train(tiny_root, part, cfg(epochs=2), resume=True, progress=False, log=lambda *a: None)
    a = read_checkpoint(tmp_path / "full" / "last.pt")
    b = read_checkpoint(part / "last.pt")
    assert a["epoch"] == b["epoch"] == 1
    for k in a["state_dict"]:
        torch.testing.assert_close(a["state_dict"][k], b["state_dict"][k], atol=0, rtol=0)
    assert a["motskit_version"] == motskit.__version__
    assert a["classes"] == ["car", "pedestrian"] and a["class_ids"] == [1, 2]
    assert a["config"]["points"]["n_fg"] == 8 and a["train_config"]["steps_per_epoch"] == 2
    rows = list(csv.DictReader(open(part / "metrics.csv")))
    assert [r["epoch"] for r in rows] == ["1", "2"]
    assert all(r["val_IDS"] != "" and r["val_AssA"] != "" for r in rows)
    assert float(rows[0]["loss"]) >= 0
    assert (part / "best.pt").exists() and json.loads((part / "run.json").read_text())["seed"] == 0
    # the validation of the best checkpoint is stored and the embedder loads from it
    best = read_checkpoint(part / "best.pt")
    assert set(best["validation"]) >= {"IDS", "AssA", "car", "pedestrian"}
    emb = load_embedder(part / "best.pt", "cpu")
    lay = KittiMOTSLayout(tiny_root)
    det = lay.load_gt("0001").frames[0]
    e = emb.embed(lay.read_image("0001", 0), det)
    assert e.shape == (4, 32) and e.dtype == np.float32 and not e[3].any()
    with pytest.raises(FileNotFoundError):
        train(tiny_root, tmp_path / "nothing", cfg(), resume=True, progress=False)


def test_cli_train_embed(tiny_root, tmp_path):
    conf = tmp_path / "c.yaml"
    conf.write_text(yaml.safe_dump({**TINY, "embedder": {"mode": "per_class", "points": {"n_fg": 8, "n_env": 4}}}))
    rc = cli_main(["train", "embed", "--data", str(tiny_root), "--config", str(conf), "--out", str(tmp_path / "o"),
                   "--epochs", "1", "--quiet"])
    assert rc == 0
    ck = read_checkpoint(tmp_path / "o" / "last.pt")
    assert ck["config"]["mode"] == "per_class" and set(k.split(".")[1] for k in ck["state_dict"]) == {"1", "2"}
    bad = tmp_path / "bad.yaml"
    bad.write_text("learning_rate: 1\n")
    assert cli_main(["train", "embed", "--data", str(tiny_root), "--config", str(bad), "--out",
                     str(tmp_path / "o2")]) == 1


def _free_port():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    p = s.getsockname()[1]
    s.close()
    return p


def test_ddp_two_gloo_processes(tiny_root, tmp_path):
    conf = tmp_path / "c.yaml"
    conf.write_text(yaml.safe_dump({**TINY, "epochs": 1, "val_sequences": []}))
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nnodes=1", "--nproc_per_node=2",
           f"--master_port={_free_port()}", "-m", "motskit.cli.main", "train", "embed",
           "--data", str(tiny_root), "--config", str(conf), "--out", str(tmp_path / "ddp"), "--quiet"]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=240, env=env)
    assert r.returncode == 0, r.stderr[-3000:]
    rec = json.loads((tmp_path / "ddp" / "run.json").read_text())
    assert rec["world_size"] == 2
    ck = read_checkpoint(tmp_path / "ddp" / "last.pt")
    assert ck["epoch"] == 0 and ck["metrics"]["steps"] == 2


def test_distance_stats_hand_computed():
    from motskit.models.pointtrack.train import distance_stats

    e = lambda *v: np.array(v, dtype=np.float32)  # noqa: E731
    rec = [("a", 0, 1, 1, e(0, 0)), ("a", 0, 2, 1, e(3, 0)), ("a", 0, 5, 2, e(9, 9)),
           ("a", 1, 1, 1, e(0, 1)), ("a", 1, 2, 1, e(3, 4)), ("a", 1, 5, 2, e(9, 9)),
           ("b", 2, 1, 1, e(100, 100))]  # another sequence, no next frame: no pairs
    st = distance_stats(rec, quantiles=(0.0, 0.5, 1.0))
    # same id: car 1 -> 1, car 2 -> 2, ped 5 -> 5; other id (same class only): car 1 vs 2 both ways
    assert st["same_id"] == {"pairs": 3, "q": [0.0, 1.0, 4.0]}
    assert st["other_id"]["pairs"] == 2
    np.testing.assert_allclose(st["other_id"]["q"], [np.hypot(3, 1), (np.hypot(3, 1) + 5) / 2, 5.0], atol=1e-4)


def test_time_cap_covers_validation(tiny_root, tmp_path):
    """A cap already spent: one step, the validation is abandoned at the deadline, the run
    ends after epoch 1 with a checkpoint (whose validation is None) and a log row."""
    out = tmp_path / "cap"
    res = train(tiny_root, out, cfg(epochs=5, max_minutes=1e-9), progress=False, log=lambda *a: None)
    assert res["epochs"] == 1
    rows = list(csv.DictReader(open(out / "metrics.csv")))
    assert len(rows) == 1 and rows[0]["steps"] == "1" and rows[0]["val_IDS"] == "" and rows[0]["val_IDS_geometry"] != ""
    ck = read_checkpoint(out / "best.pt")
    assert ck["validation"] is None and ck["distance_stats"] is None
    # without a cap the validation stores the distance scale of the GT ids
    full = train(tiny_root, tmp_path / "nocap", cfg(epochs=1), progress=False, log=lambda *a: None)
    ck = read_checkpoint(tmp_path / "nocap" / "last.pt")
    assert full["epochs"] == 1 and ck["distance_stats"]["same_id"]["pairs"] > 0
    assert ck["distance_stats"] == ck["validation"]["distances"]
