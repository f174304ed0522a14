"""The association benchmark's pseudo-ground truth (a linking rule that is not a tracker's
gate), its damage profiles and its oracles."""

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

from motskit.data import masks as mk
from motskit.data.containers import Detections, Sequence

BENCH = Path(__file__).resolve().parents[2] / "benchmarks" / "association.py"


def _bench():
    spec = importlib.util.spec_from_file_location("association_bench", BENCH)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up there
    spec.loader.exec_module(mod)
    return mod


def _seq(xs, w=20, h=20):
    """One id (7) per frame, a w x h box whose left edge is at xs[t] (None: absent)."""
    H, W = 60, 400
    frames = {}
    for t, x in enumerate(xs):
        if x is None:
            continue
        bm = np.zeros((1, H, W), bool)
        bm[0, 20:20 + h, x:x + w] = True
        frames[t] = Detections(H, W, np.array([1]), np.array([1.0]), np.array([7]), rles=mk.encode(bm))
    return Sequence("s", H, W, frames, len(xs))


def _ids(seq):
    return [int(seq.frames[t].ids[0]) if t in seq.frames else None for t in range(seq.num_frames)]


def test_consecutive_masks_link_by_distance_within_three_sizes():
    b = _bench()
    # 20x20: size 20; 100 -> 160 is 60 px (links), 160 -> 221 is 61 px with no overlap (splits)
    assert b.LINK_JUMP == 3.0
    assert _ids(b.pseudo_gt(_seq([100, 160, 221]), cls=1)) == [1001, 1001, 1002]
    assert _ids(b.pseudo_gt(_seq([100, 120, 141]), cls=1, jump=1.0)) == [1001, 1001, 1002]


def test_overlap_links_where_the_distance_does_not():
    b = _bench()
    # a 60x10 box (size 24.5) moving 30 px: too far for the distance rule, IoU 300/900 = 0.33
    assert _ids(b.pseudo_gt(_seq([100, 130], w=60, h=10), cls=1, jump=1.0)) == [1001, 1001]
    assert _ids(b.pseudo_gt(_seq([100, 130], w=60, h=10), cls=1, jump=1.0, link_iou=0.5)) == [1001, 1002]


@pytest.mark.parametrize("dx,same", [(40, True), (41, False)])
def test_distance_allowance_grows_with_the_gap_and_ignores_velocity(dx, same):
    b = _bench()
    # gap 3: (1 + 0.5 * 2) * 20 = 40 px from the last centre, whatever the object's velocity
    xs = [40, 60, 100, None, None, 100 + dx]
    out = _ids(b.pseudo_gt(_seq(xs), cls=1, jump=1.0))
    assert out[0] == out[1] != out[2]  # 40 px in one frame: a jump
    assert (out[5] == out[2]) == same


def test_gap_longer_than_link_gap_splits():
    b = _bench()
    xs = [100] + [None] * 11 + [100]  # gap of 12 frames > link_gap 10, same place
    assert _ids(b.pseudo_gt(_seq(xs), cls=1))[::12] == [1001, 1002]
    assert _ids(b.pseudo_gt(_seq(xs), cls=1, link_gap=12))[::12] == [1001, 1001]


def test_damage_profiles_and_oracles():
    b = _bench()
    H, W = 120, 400
    frames = {}
    for t in range(40):  # three 20x20 objects moving 3 px / frame
        bm = np.zeros((3, H, W), bool)
        for k in range(3):
            bm[k, 10 + 35 * k:30 + 35 * k, 20 + 3 * t + 100 * k:40 + 3 * t + 100 * k] = True
        frames[t] = Detections(H, W, np.ones(3), np.ones(3), np.array([1001, 1002, 1003]), rles=mk.encode(bm))
    gt = Sequence("s", H, W, frames, 40)
    p = b.PROFILES["noisy"]
    dets = b.damage(gt, 1, np.random.default_rng(0), p)
    true_c = {(t, int(i)): c for t, d in gt.frames.items() for i, c in zip(d.ids, d.centres)}
    n_true = n_fp = 0
    for t, d in dets.frames.items():
        for i, s, c in zip(d.ids, d.scores, d.centres):
            if i > 0:
                n_true += 1
                assert np.abs(c - true_c[(t, int(i))]).max() <= 4 + 2  # jitter <= 4 px, morph <= 2 px
                assert p.tp_score[0] <= s <= p.tp_score[1]
            else:
                n_fp += 1
                assert p.fp_score[0] <= s <= p.fp_score[1]
    assert 0 < n_true < 3 * 40 and n_fp > 0  # misses and bursts drop some, false positives added
    assert p.fp_score[1] > p.tp_score[0]  # score ranges overlap
    clean, _ = b.oracle(dets, clean=True)
    kept, _ = b.oracle(dets, clean=False)
    assert all((d.ids > 0).all() for d in clean.values())
    assert sum(len(d) for d in kept.values()) > sum(len(d) for d in clean.values())
    same = b.damage(gt, 1, np.random.default_rng(0), p)
    assert all(np.array_equal(same.frames[t].ids, d.ids) for t, d in dets.frames.items())


def test_trackhelper_reference_follows_the_spec():
    """The benchmark's TrackHelper reference (timing only) links by mask IoU with the spec's
    car values, births every unmatched detection, and forgets a track after keep_alive
    frames; on a scene without ties it gives the same partition as the `pointtrack` preset."""
    B = _bench()
    from motskit.tracking import Tracker, load_tracker_config

    H, W = 60, 400

    def frame(xs):
        bm = np.zeros((len(xs), H, W), bool)
        for k, x in enumerate(xs):
            bm[k, 10:40, x:x + 30] = True
        return mk.encode(bm)

    pt = load_tracker_config("pointtrack")
    c = pt.car
    ref = B.TrackHelperReference(c.emb_scale, c.emb_offset, c.iou_weight, c.threshold, keep_alive=2)
    scene = {0: [10, 100], 1: [14, 104, 250], 2: [18, 108, 254], 6: [20, 110]}
    got = {t: ref.update(frame(xs), t).tolist() for t, xs in scene.items()}
    # frames 1-2: both tracks continue, the new mask at 250 is born as id 3; frame 6 is past
    # keep_alive 2 for every track: all new ids
    assert got == {0: [1, 2], 1: [1, 2, 3], 2: [1, 2, 3], 6: [4, 5]}
    tr = Tracker(load_tracker_config("pointtrack", {"lifecycle": {"keep_alive": 2}}))
    mine = {}
    for t, xs in scene.items():
        r = frame(xs)
        out = tr.update(Detections(H, W, np.ones(len(r)), np.ones(len(r)), np.full(len(r), -1), rles=r), frame=t)
        mine[t] = out.ids.tolist()
    part = lambda d: [[i for i in d[t]] for t in sorted(d)]  # noqa: E731
    first = {v: k + 1 for k, v in enumerate(dict.fromkeys(i for t in sorted(mine) for i in mine[t]))}
    assert [[first[i] for i in row] for row in part(mine)] == part(got)


def test_link_stats_counts_steady_movers_the_rule_splits(tmp_path, monkeypatch):
    B = _bench()
    from motskit.data import kitti_mots

    # id 7 moves 61 px/frame (20x20 box, size 20, link rule 3 sizes): every adjacent link is
    # split, all but the first in steady motion; id 8 moves 5 px/frame: every link kept
    H, W = 60, 600
    frames = {}
    for t in range(5):
        bm = np.zeros((2, H, W), bool)
        bm[0, 5:25, 10 + 61 * t:30 + 61 * t] = True
        bm[1, 35:55, 300 + 5 * t:320 + 5 * t] = True
        frames[t] = Detections(H, W, np.full(2, 1), np.ones(2), np.array([7, 8]), rles=mk.encode(bm))
    (tmp_path / "car").mkdir()
    kitti_mots.write_txt(tmp_path / "car" / "0000.txt", frames)
    monkeypatch.setitem(B.TUNE, "car", ["0000"])
    got = B.link_stats(tmp_path, "car", "tune", None)
    assert got == {"class": "car", "split": "tune", "tracklets": 6, "adjacent_links_kept": 4,
                   "adjacent_links_split": 4, "split_in_steady_motion": 3}


def test_link_jump_option_reaches_the_pseudo_gt(tmp_path):
    """`--link-jump` changes the distance rule of the loaded pseudo-GT: a 20-px box moving 50
    px per frame splits at 1 size, links at 3 (the default)."""
    b = _bench()
    from motskit.data import kitti_mots

    seq = _seq([100, 150, 200])
    (tmp_path / "car").mkdir()
    kitti_mots.write_txt(tmp_path / "car" / "0000.txt", seq.frames)
    assert b.parser().parse_args([]).link_jump == 3.0
    three = b.load_class(tmp_path, "car", None, None)["0000"]
    one = b.load_class(tmp_path, "car", None, None, b.parser().parse_args(["--link-jump", "1"]).link_jump)["0000"]
    assert _ids(one) == [1001, 1002, 1003] and _ids(three) == [1001, 1001, 1001]


def test_online_oracle_reports_each_id_from_its_kth_detection():
    b = _bench()
    H, W = 60, 400
    # id 7 in frames 0, 1, 3, 4 (a gap does not reset its count); false positive -1 in frames 1, 2
    # and -2 in frame 4 only
    layout = {0: [7], 1: [7, -1], 2: [-1], 3: [7], 4: [7, -2]}
    frames = {}
    for t, ids in layout.items():
        bm = np.zeros((len(ids), H, W), bool)
        for k in range(len(ids)):
            bm[k, 10:20, 30 + 60 * k:40 + 60 * k] = True
        frames[t] = Detections(H, W, np.ones(len(ids)), np.full(len(ids), 0.9), np.array(ids), rles=mk.encode(bm))
    dets = Sequence("s", H, W, frames, 5)

    def reported(k):
        out, _ = b.online_oracle(dets, k)
        return {t: sorted(int(i) for i in d.ids) for t, d in out.items()}

    fp1, fp2 = 10 ** 7 + 1, 10 ** 7 + 2
    assert reported(1) == {0: [7], 1: [7, fp1], 2: [fp1], 3: [7], 4: [7, fp2]}
    assert reported(2) == {1: [7], 2: [fp1], 3: [7], 4: [7]}
    assert reported(3) == {3: [7], 4: [7]}
    kept, _ = b.oracle(dets, clean=False)  # k = 1 is the oracle that keeps false positives
    assert {t: sorted(int(i) for i in d.ids) for t, d in kept.items()} == reported(1)


def test_held_out_profiles_leave_the_reported_profiles_seeds_alone():
    b = _bench()
    # make_dets seeds each profile by its index in ALL_PROFILES: the four come first, unchanged
    assert list(b.ALL_PROFILES)[:len(b.PROFILES)] == list(b.PROFILES)
    assert not set(b.HELD_OUT) & (set(b.PROFILES) | set(b.TUNE_PROFILES))
    assert b.parser().parse_args([]).profiles == list(b.PROFILES)  # run only when named
