"""End-to-end pipeline: segment -> embed -> track -> KITTI MOTS txt -> eval."""

from __future__ import annotations

import json

import numpy as np
import pytest

from motskit.cli.main import main
from motskit.data import kitti_mots as km
from motskit.data.classes import IGNORE
from motskit.data.synth import SynthConfig, generate
from motskit.eval import evaluate, load_for_eval
from motskit.app.sources import iter_frames
from motskit.app.track import track_one
from motskit.pipeline import MOTSPipeline
from motskit.tracking import Tracker, load_tracker_config
from tests.app.test_streaming import OracleSegmenter  # GT masks, ids stripped, scores from the area


@pytest.fixture(scope="module")
def synth_root(tmp_path_factory):
    root = tmp_path_factory.mktemp("synth")
    generate(root, SynthConfig(width=320, height=96, frames=12, sequences=1, seed=5), progress=False,
             overwrite=True)
    return root


def test_oracle_detections_give_perfect_detection_scores(synth_root, tmp_path):
    layout = km.KittiMOTSLayout(synth_root)
    seq = layout.load_gt("0000")
    n_gt = sum(int((d.classes != IGNORE).sum()) for d in seq.frames.values())
    pipe = MOTSPipeline(OracleSegmenter(seq), Tracker(load_tracker_config("default")))
    out = tmp_path / "res"
    n = track_one(pipe, layout.image_dir / "0000", out / "0000.txt", progress=False)
    assert n == 12
    gt, res = load_for_eval(synth_root, out)
    rep = evaluate(gt, res)
    tp = rep.combined["car"]["TP"] + rep.combined["pedestrian"]["TP"]
    fp = rep.combined["car"]["FP"] + rep.combined["pedestrian"]["FP"]
    assert tp == n_gt and fp == 0
    assert rep.combined["car"]["MOTSP"] == pytest.approx(1.0)
    timings = pipe.timer.summary()
    assert set(timings) == {"segmentation", "association"} and timings["association"]["n"] == 12


def _tiny_checkpoints(tmp_path):
    import torch

    from motskit.models.pointtrack import EmbedderConfig, save_checkpoint
    from motskit.models.pointtrack.embedder import build_model
    from motskit.models.solov2 import SOLOv2, preset, save_segmenter

    torch.manual_seed(0)
    cfg = preset("tiny", test_scale=(320, 96))
    seg = save_segmenter(SOLOv2(cfg), tmp_path / "seg.pt")
    ecfg = EmbedderConfig()
    emb = save_checkpoint(tmp_path / "emb.pt", build_model(ecfg), ecfg)
    return seg, emb


def test_track_cli_is_deterministic_and_records_the_run(synth_root, tmp_path):
    seg, emb = _tiny_checkpoints(tmp_path)
    outs = []
    for k in range(2):
        out = tmp_path / f"out{k}"
        rc = main(["track", str(synth_root), "--out", str(out), "--segmenter", str(seg), "--embedder", str(emb),
                   "--quiet", "--max-frames", "4"])
        assert rc == 0
        outs.append(out)
    a, b = ((o / "0000.txt").read_bytes() for o in outs)
    assert a == b
    km.read_txt(outs[0] / "0000.txt")  # valid, disjoint
    rec = json.loads((outs[0] / "run.json").read_text())
    assert rec["seed"] == 0 and rec["config"]["pipeline"]["embedder"] == str(emb)
    assert "versions" in rec and rec["frames"] == {"0000": 4}
    assert (outs[0] / "0000_overlay.mp4").stat().st_size > 0
    t = json.loads((outs[0] / "timings.json").read_text())
    assert t["segmentation"]["n"] == 4


def test_track_cli_bad_source_fails_cleanly(tmp_path, capsys):
    rc = main(["track", str(tmp_path / "nope.mp4"), "--out", str(tmp_path / "o"), "--quiet"])
    assert rc == 1
    assert "nope.mp4" in capsys.readouterr().err


def test_video_source_reads_real_video(real_data):
    frames = list(iter_frames(real_data / "videos" / "bikes.mp4", max_frames=3))
    assert [t for t, _ in frames] == [0, 1, 2]
    assert frames[0][1].shape == (272, 640, 3) and frames[0][1].dtype == np.uint8


def test_segmenter_substages_are_charged_apart(synth_root, monkeypatch):
    """A segmenter that times part of its own work (Spatial Embeddings: clustering) gets that
    part as its own stage, and segmentation is charged the rest only."""
    import motskit.pipeline as pl

    seq = km.KittiMOTSLayout(synth_root).load_gt("0000")
    seg = OracleSegmenter(seq)
    seg.last_substages = {"clustering": 0.125}
    pipe = MOTSPipeline(seg, Tracker(load_tracker_config("default")))
    clock = iter([10.0, 10.5, 10.6] * 3)  # start, end of predict, end of association
    monkeypatch.setattr(pipe.timer, "_now", lambda: next(clock))
    img = np.zeros((96, 320, 3), np.uint8)
    for t in range(3):
        pipe.step(img, t)
    s = pipe.timer.summary()
    assert s["segmentation"]["mean_ms"] == pytest.approx(375.0) and s["segmentation"]["n"] == 3
    assert s["clustering"]["mean_ms"] == pytest.approx(125.0) and s["clustering"]["n"] == 3
    assert s["association"]["mean_ms"] == pytest.approx(100.0)
    assert "clustering        125.00" in pl.format_timings(s) and "overall           600.00" in pl.format_timings(s)


def test_spatial_embeddings_segmenter_reports_its_clustering_time(monkeypatch):
    import time as _time

    import torch

    from motskit.models.spatial_embeddings import SEConfig, SESegmenter
    from tests.models.spatial_embeddings.test_cluster import make_map, rect, unit
    from tests.models.spatial_embeddings.test_segmenter import FixedMap

    raw = make_map([(rect(2, 12, 2, 20), (unit(10), 7 / 1023), unit(3), 0.97)])
    seg = SESegmenter(FixedMap(raw), SEConfig(pad_to=None, min_pixel=50))
    slow = seg.cluster
    monkeypatch.setattr(seg, "cluster", lambda r: (_time.sleep(0.05), slow(r))[1])
    pipe = MOTSPipeline(seg, Tracker(load_tracker_config("default")))
    with torch.no_grad():
        out = pipe.step(np.zeros((24, 48, 3), np.uint8), 0)
    assert len(out) == 1 and seg.last_substages["clustering"] >= 0.05
    assert pipe.timer.summary()["clustering"]["mean_ms"] >= 50.0
