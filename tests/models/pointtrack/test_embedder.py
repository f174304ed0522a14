"""Embedder: checkpoint round trip, per-sequence seeding, RLE vs bitmap detections, tensor
images, bad checkpoints, and `motskit associate --embedder` end to end."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from motskit.cli.main import main as cli_main
from motskit.data.containers import Detections
from motskit.data.kitti_mots import KittiMOTSLayout, read_txt
from motskit.models.pointtrack import Embedder, load_embedder, save_checkpoint
from motskit.models.pointtrack.config import EmbedderConfig, NetworkConfig, PointCloudConfig
from motskit.models.pointtrack.embedder import build_model


def small_cfg(mode="conditioned"):
    return EmbedderConfig(mode=mode, points=PointCloudConfig(n_fg=16, n_env=8), net=NetworkConfig(width=0.25))


@pytest.fixture
def ckpt(tmp_path):
    torch.manual_seed(0)
    cfg = small_cfg()
    model = build_model(cfg)
    return save_checkpoint(tmp_path / "e.pt", model, cfg), model, cfg


def frame(tiny_root, t=3):
    lay = KittiMOTSLayout(tiny_root)
    return lay.read_image("0000", t), lay.load_gt("0000").frames[t]


def test_roundtrip_and_reset(ckpt, tiny_root):
    path, model, cfg = ckpt
    img, det = frame(tiny_root)
    emb = load_embedder(path, "cpu", points=None)
    direct = Embedder(model, cfg, "cpu")
    a = emb.embed(img, det)
    assert a.shape == (len(det), 32) and a.dtype == np.float32
    np.testing.assert_array_equal(a, direct.embed(img, det))
    b = emb.embed(img, det)  # the generator moved on: other points
    assert not np.array_equal(a, b)
    emb.reset()
    np.testing.assert_array_equal(emb.embed(img, det), a)
    emb.reset(seed=5)
    assert not np.array_equal(emb.embed(img, det), a)
    # bitmaps-only detections (boxes from the masks) and a tensor image give the same result
    emb.reset(0)
    bm = Detections.from_bitmaps(det.get_bitmaps(), det.classes)
    np.testing.assert_array_equal(emb.embed(torch.from_numpy(img), bm), a)
    assert emb.embed(img, Detections.empty(*img.shape[:2])).shape == (0, 32)
    # the split used by the pipeline's per-stage timing
    emb.reset(0)
    np.testing.assert_array_equal(emb.embed_clouds(emb.point_clouds(img, det)), a)


def test_auto_points_on_cpu(ckpt):
    path, _, _ = ckpt
    e = load_embedder(path, "cpu")
    assert (e.points.n_fg, e.points.n_env) == (16, 8)  # never more than trained with on the CPU


def test_bad_checkpoints(tmp_path, ckpt, tiny_root):
    with pytest.raises(FileNotFoundError):
        load_embedder(tmp_path / "missing.pt")
    bad = tmp_path / "bad.pt"
    torch.save({"hello": 1}, bad)
    with pytest.raises(ValueError, match="not a motskit PointTrack checkpoint"):
        load_embedder(bad)
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="cannot read"):
        load_embedder(junk)
    path, model, cfg = ckpt
    ck = torch.load(path, weights_only=False)
    ck["config"]["net"]["width"] = 0.5
    torch.save(ck, tmp_path / "mismatch.pt")
    with pytest.raises(ValueError, match="do not match"):
        load_embedder(tmp_path / "mismatch.pt")
    img, det = frame(tiny_root)
    with pytest.raises(ValueError, match="image size"):
        load_embedder(path).embed(img[:10], det)


def test_associate_cli_with_embedder(ckpt, tiny_root, tmp_path):
    path, _, _ = ckpt
    out = tmp_path / "tracks"
    rc = cli_main(["associate", "--detections", str(tiny_root / "instances_txt"), "--out", str(out),
                   "--images", str(tiny_root / "training" / "image_02"), "--embedder", str(path), "--quiet"])
    assert rc == 0
    res = read_txt(out / "0000.txt")
    # the same as tracking by hand with a fresh embedder (the first sequence starts at seed 0)
    from motskit.tracking import Tracker, load_tracker_config

    emb = load_embedder(path, "cpu")
    lay = KittiMOTSLayout(tiny_root)
    tracker = Tracker(load_tracker_config("default"))
    det_seq = read_txt(tiny_root / "instances_txt" / "0000.txt", with_scores=True, ignore_ids=True)
    for t in range(det_seq.num_frames):
        det = det_seq.frame(t)
        det.embeddings = emb.embed(lay.read_image("0000", t), det)
        want = tracker.update(det, frame=t)
        got = res.frame(t)
        assert sorted(got.ids.tolist()) == sorted(want.ids.tolist())
    assert len(res.frames) == 8


def test_bundled_weights_tell_the_two_cars_apart(tiny_root):
    """The committed embedder (trained on synth data) loads, and on the hand-made frames the
    same car one frame later is closer than the other car (red vs blue, crossing)."""
    from pathlib import Path

    import motskit

    path = Path(motskit.__file__).parent / "weights" / "pointtrack_synth_cpu.pt"
    emb = load_embedder(path, "cpu")
    assert emb.cfg.mode == "per_class" and emb.dim == 32
    lay = KittiMOTSLayout(tiny_root)
    gt = lay.load_gt("0000")
    e = {t: emb.embed(lay.read_image("0000", t), gt.frames[t]) for t in range(8)}
    wins = 0
    for t in range(7):
        same = np.linalg.norm(e[t][0] - e[t + 1][0]) + np.linalg.norm(e[t][1] - e[t + 1][1])
        other = np.linalg.norm(e[t][0] - e[t + 1][1]) + np.linalg.norm(e[t][1] - e[t + 1][0])
        wins += same < other
    assert wins == 7
