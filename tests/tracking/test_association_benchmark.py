"""The association benchmark's pseudo-ground truth: how PointTrack's reused ids are split."""

import importlib.util
from pathlib import Path

import numpy as np

from motskit.data import masks as mk
from motskit.data.containers import Detections, Sequence

BENCH = Path(__file__).resolve().parents[2] / "benchmarks" / "association.py"


def _bench():
    spec = importlib.util.spec_from_file_location("association_bench", BENCH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _seq(xs):
    """One id (7) per frame, a 20x20 square whose left edge is at xs[t] (None: absent)."""
    h, w = 60, 400
    frames = {}
    for t, x in enumerate(xs):
        if x is None:
            continue
        bm = np.zeros((1, h, w), bool)
        bm[0, 20:40, x:x + 20] = True
        frames[t] = Detections(h, w, np.array([1]), np.array([1.0]), np.array([7]), rles=mk.encode(bm))
    return Sequence("s", h, w, frames, len(xs))


def _ids(seq):
    return [int(seq.frames[t].ids[0]) if t in seq.frames else None for t in range(seq.num_frames)]


def test_noisy_velocity_does_not_cut_a_still_object():
    # size 20: 100 -> 130 links (second mask: within 2 x 20 of the last centre); the velocity
    # is then 30, predicting 160; 132 is 28 px off (> 1 x 20) but 2 px from the last centre
    # (<= 0.5 x 20), so it links; 300 is far from both: a new tracklet.
    b = _bench()
    out = _ids(b.pseudo_gt(_seq([100, 130, 132, 300]), cls=1))
    assert out == [1001, 1001, 1001, 1002]
    # without the last-centre rule the noisy velocity cuts at frame 2
    out = _ids(b.pseudo_gt(_seq([100, 130, 132, 300]), cls=1, still_jump=0.0))
    assert out == [1001, 1001, 1002, 1003]


def test_gap_longer_than_link_gap_splits():
    b = _bench()
    xs = [100] + [None] * 11 + [100]  # gap of 12 frames > link_gap 10, same place
    assert _ids(b.pseudo_gt(_seq(xs), cls=1))[::12] == [1001, 1002]
    assert _ids(b.pseudo_gt(_seq(xs), cls=1, link_gap=12))[::12] == [1001, 1001]
