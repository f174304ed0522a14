"""Outputs are written frame by frame (.partial, renamed when complete), inputs released
as they are tracked, and the constant-memory associate gives the same file as tracking the
whole sequence in memory."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from motskit.app.associate import associate_dir, relabel_file, track_file, track_sequence
from motskit.app.track import track_one
from motskit.data import kitti_mots as km
from motskit.data.classes import IGNORE
from motskit.pipeline import MOTSPipeline
from motskit.tracking import Tracker, load_tracker_config


class OracleSegmenter:
    """The GT masks of each frame (ids stripped); raises at frame `fail_at`."""

    def __init__(self, seq, fail_at=None):
        self.seq, self.t, self.fail_at = seq, 0, fail_at

    def predict(self, images, min_score=0.0):
        if self.t == self.fail_at:
            raise RuntimeError(f"segmenter failed at frame {self.t}")
        det = self.seq.frame(self.t)
        self.t += 1
        det = det.select(det.classes != IGNORE)
        det.ids = np.full(len(det), -1)
        det.scores = (0.5 + 0.5 * det.areas / max(1, det.areas.max())).astype(np.float32)
        return [det]


def _in_memory(seq_path, out_path, cfg):
    seq = km.read_txt(seq_path, with_scores=True, ignore_ids=True)
    km.write_txt(out_path, track_sequence(seq, cfg))


def test_streaming_associate_equals_in_memory_tracking(synth_root, tmp_path):
    cfg = load_tracker_config("default")
    assert cfg.stitch.max_gap > 0  # stitching (the two-pass relabelling) is exercised
    dets = tmp_path / "dets"
    shutil.copytree(synth_root / "instances_txt", dets)
    stats = associate_dir(dets, tmp_path / "out", cfg, progress=False)
    for f in sorted(dets.glob("*.txt")):
        _in_memory(f, tmp_path / "ref" / f.name, cfg)
        assert (tmp_path / "out" / f.name).read_bytes() == (tmp_path / "ref" / f.name).read_bytes()
        assert stats[f.stem]["tracked_masks"] == len((tmp_path / "ref" / f.name).read_text().splitlines())
    assert not list((tmp_path / "out").glob("*.partial"))


def test_streaming_associate_equals_in_memory_on_real_detections(real_data, tmp_path):
    cfg = load_tracker_config("default")
    src = real_data / "pointtrack_kitti_mots_test" / "car"
    dets = tmp_path / "dets"
    dets.mkdir()
    for name in ("0001.txt", "0005.txt"):
        shutil.copy(src / name, dets / name)
    stats = associate_dir(dets, tmp_path / "out", cfg, progress=False)
    assert sum(s["stitched_pairs"] for s in stats.values()) > 0  # ids were relabelled
    for name in ("0001.txt", "0005.txt"):
        _in_memory(dets / name, tmp_path / "ref" / name, cfg)
        assert (tmp_path / "out" / name).read_bytes() == (tmp_path / "ref" / name).read_bytes()


def test_track_file_releases_input_frames(synth_root, tmp_path):
    seq = km.read_txt(synth_root / "instances_txt" / "0000.txt", with_scores=True, ignore_ids=True)
    assert len(seq.frames) > 0
    track_file(seq, tmp_path / "o.txt", load_tracker_config("default"))
    assert seq.frames == {}
    km.read_txt(tmp_path / "o.txt")  # valid, disjoint


def test_relabel_file_rewrites_only_ids(tmp_path):
    src = tmp_path / "a.txt"
    src.write_text("0 1001 1 4 4 abc\n1 1002 1 4 4 de f\n2 2001 2 4 4 x\n")
    relabel_file(src, tmp_path / "b.txt", lambda i: {1002: 1001}.get(i, i))
    assert (tmp_path / "b.txt").read_text() == "0 1001 1 4 4 abc\n1 1001 1 4 4 de f\n2 2001 2 4 4 x\n"


def test_track_writes_each_frame_and_keeps_a_partial_file_on_failure(synth_root, tmp_path):
    layout = km.KittiMOTSLayout(synth_root)
    seq = layout.load_gt("0000")
    pipe = MOTSPipeline(OracleSegmenter(seq, fail_at=4), Tracker(load_tracker_config("default")))
    out = tmp_path / "res"
    with pytest.raises(RuntimeError, match="frame 4"):
        track_one(pipe, layout.image_dir / "0000", out / "0000.txt", progress=False,
                  trajectories=out / "0000_trajectories.jsonl", boxes=out / "0000_boxes.csv",
                  video_out=out / "0000_overlay.mp4")
    assert not (out / "0000.txt").exists() and not (out / "0000_boxes.csv").exists()
    assert not (out / "0000_overlay.mp4").exists() and not (out / "0000_overlay.partial.mp4").exists()
    lines = (out / "0000.txt.partial").read_text().splitlines()
    assert lines and {int(s.split()[0]) for s in lines} <= {0, 1, 2, 3}
    assert (out / "0000_boxes.csv.partial").read_text().count("\n") > 1


def test_track_outputs_trajectories_and_boxes(synth_root, tmp_path):
    layout = km.KittiMOTSLayout(synth_root)
    seq = layout.load_gt("0000")
    pipe = MOTSPipeline(OracleSegmenter(seq), Tracker(load_tracker_config("default")))
    out = tmp_path / "res"
    n = track_one(pipe, layout.image_dir / "0000", out / "0000.txt", progress=False,
                  trajectories=out / "t.jsonl", boxes=out / "b.csv", predict_steps=3)
    assert n == seq.num_frames
    res = km.read_txt(out / "0000.txt")
    tracks = [json.loads(s) for s in (out / "t.jsonl").read_text().splitlines()]
    # every written mask is in exactly one trajectory, with its box and centre of mass
    per = {(o["frame"], tr["id"]): (tr, o) for tr in tracks for o in tr["frames"]}
    n_masks = sum(len(d) for d in res.frames.values())
    assert len(per) == n_masks
    for t, d in res.frames.items():
        for k in range(len(d)):
            tr, o = per[(t, int(d.ids[k]))]
            assert tr["class_id"] == int(d.classes[k])
            np.testing.assert_allclose(o["box"], d.boxes[k], atol=0.05)
            np.testing.assert_allclose(o["centre"], d.centres[k], atol=0.01)
            assert len(o["predicted_centres"]) == 3
    rows = (out / "b.csv").read_text().splitlines()
    assert rows[0].startswith("frame,id,bb_left") and len(rows) == 1 + n_masks
    f, i, x, y, w, h = (float(v) for v in rows[1].split(",")[:6])
    d = res.frames[int(f) - 1]
    k = list(d.ids).index(int(i))
    np.testing.assert_allclose([x, y, x + w, y + h], d.boxes[k], atol=0.05)


def test_rle_centres_equal_the_decoded_centres_of_mass():
    from motskit.data import masks as mk

    rng = np.random.default_rng(1)
    m = np.zeros((6, 37, 53), bool)
    for k in range(4):
        m[k, rng.integers(0, 30):rng.integers(31, 37), rng.integers(0, 40):rng.integers(41, 53)] = True
    m[1] = rng.random((37, 53)) < 0.3  # many runs, across columns
    m[4] = True  # the whole frame (one run)
    # m[5] empty
    got, want = mk.rle_centres(mk.encode(m)), mk.mask_centres(m)
    assert np.isnan(got[5]).all() and np.isnan(want[5]).all()
    np.testing.assert_allclose(got[:5], want[:5], rtol=0, atol=1e-4)


def test_pipeline_timer_keeps_running_sums_only():
    from motskit.pipeline import StageTimer

    durations = [0.010, 0.030, 0.020, 0.050]
    clock = iter(np.cumsum([0.0] + durations).tolist())
    t = StageTimer("cpu", keep_samples=False)
    t._now = lambda: next(clock)
    t0 = t.start()
    for _ in durations:
        t0 = t.stop("segmentation", t0)
    s = t.summary()["segmentation"]
    assert t.times == {} and s["n"] == 4
    assert s["mean_ms"] == pytest.approx(1000 * np.mean(durations))
    assert s["std_ms"] == pytest.approx(1000 * np.std(durations))
