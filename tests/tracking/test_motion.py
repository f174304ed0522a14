"""The motion model (motskit.tracking.motion) with asymmetric values: a momentum of 0.8, a
re-detection after a gap of 3 frames, a growing mask, camera motion. Each number below is
computed by hand from the formulas in the module docstring."""

from __future__ import annotations

import math

import numpy as np
import pytest

from motskit import config as cfgmod
from motskit.data.containers import Detections
from motskit.tracking import Tracker, TrackerConfig
from motskit.tracking import motion

H, W = 60, 160


def frame(objs):
    """objs: list of (x, y, cls, w, h) boxes."""
    if not objs:
        return Detections.empty(H, W)
    bms = np.zeros((len(objs), H, W), bool)
    for k, (x, y, _, w, h) in enumerate(objs):
        bms[k, y:y + h, x:x + w] = True
    return Detections.from_bitmaps(bms, [o[2] for o in objs])


def cfg(**sections) -> TrackerConfig:
    sim = dict(emb_scale=1.0, emb_offset=0.0, iou_weight=1.0, threshold=-1.0)
    data = cfgmod._deep_update({"car": dict(sim), "pedestrian": dict(sim), "motion": dict(predict=True)}, sections)
    return cfgmod.from_dict(TrackerConfig, data)


def state(tr):
    T = tr.tracks
    assert len(T) == 1
    return T.pos[0], T.vel[0], math.exp(T.log_size[0]), T.vlog[0]


def test_momentum_weighs_the_old_velocity():
    # m = 0.8: first step velocity taken as is (4), then v = 0.8 * 4 + 0.2 * 8 = 4.8
    tr = Tracker(cfg(motion=dict(momentum=0.8)))
    for t, x in enumerate((10, 14, 22)):
        tr.update(frame([(x, 20, 1, 10, 10)]), frame=t)
    pos, vel, _, _ = state(tr)
    np.testing.assert_allclose(vel, [4.8, 0.0])
    np.testing.assert_allclose(pos, [26.5, 24.5])


def test_redetection_after_a_gap_of_3_frames():
    # v = 4 after frames 0, 1; unseen in 2, 3; back at frame 4, 18 px further: per-frame step
    # s = 18 / 3 = 6, observation-centric re-update over 3 virtual frames with m = 0.8:
    # v = 6 + 0.8^3 (4 - 6) = 4.976
    tr = Tracker(cfg(motion=dict(momentum=0.8), lifecycle=dict(keep_alive=5)))
    tr.update(frame([(10, 20, 1, 10, 10)]), frame=0)
    tr.update(frame([(14, 20, 1, 10, 10)]), frame=1)
    out = tr.update(frame([(32, 20, 1, 10, 10)]), frame=4)
    assert out.ids.tolist() == [1001]
    pos, vel, _, _ = state(tr)
    np.testing.assert_allclose(vel, [6 + 0.8 ** 3 * (4 - 6), 0.0])
    np.testing.assert_allclose(pos, [36.5, 24.5])


def test_growing_mask_scale_rate_and_prediction():
    # 10x10 -> 12x12: size 10 -> 12, log-size rate log 1.2 per frame; two frames ahead the
    # predicted size is 12 * 1.2^2 = 17.28 (centre 24.5 -> 25.5: 1 px / frame, + 2)
    tr = Tracker(cfg(motion=dict(momentum=0.8)))
    tr.update(frame([(20, 20, 1, 10, 10)]), frame=0)
    tr.update(frame([(20, 20, 1, 12, 12)]), frame=1)
    T = tr.tracks
    _, vel, size, vlog = state(tr)
    assert size == pytest.approx(12.0) and vlog == pytest.approx(math.log(1.2))
    c, s = motion.predict(T.pos, T.log_size, T.vel, T.vlog, T.has_vel, np.array([2]))
    assert s[0] == pytest.approx(12 * 1.2 ** 2)
    np.testing.assert_allclose(c[0], [25.5 + 2, 25.5 + 2])
    # the size change is clipped at a factor 2
    _, s = motion.predict(T.pos, T.log_size, T.vel, T.vlog, T.has_vel, np.array([10]))
    assert s[0] == pytest.approx(24.0)


@pytest.mark.parametrize("dx,same", [(17, True), (21, False)])
def test_gate_uses_the_predicted_size_of_a_growing_mask(dx, same):
    # 10x10 -> 14x14 around the same centre (24.5, 24.5): predicted size 14 * 1.4 = 19.6 at
    # the next frame, so a detection 17 px away is inside the 1-size gate (it would not be
    # with the last size, 14), 21 px is outside
    tr = Tracker(cfg(gate=dict(centre=1.0)))
    tr.update(frame([(20, 20, 1, 10, 10)]), frame=0)
    tr.update(frame([(18, 18, 1, 14, 14)]), frame=1)
    out = tr.update(frame([(15 + dx, 15, 1, 20, 20)]), frame=2)
    assert out.ids.tolist() == ([1001] if same else [1002])


def test_update_closed_form_equals_stepping_through_virtual_observations():
    rng = np.random.default_rng(0)
    pos, z = rng.normal(size=(4, 2)) * 10, rng.normal(size=(4, 2)) * 10
    ls, zl = rng.normal(size=4), rng.normal(size=4)
    vel, vl = rng.normal(size=(4, 2)), rng.normal(size=4)
    has = np.array([True, True, True, False])
    gap = np.array([1, 2, 3, 5])
    m = 0.7
    p2, l2, v2, r2 = motion.update(pos, ls, vel, vl, has, z, zl, gap, m)
    for k in range(4):
        p, v, lk, r = pos[k].copy(), vel[k].copy(), ls[k], vl[k]
        for i in range(1, gap[k] + 1):  # virtual observations on the line from pos to z
            zi = pos[k] + (z[k] - pos[k]) * i / gap[k]
            zli = ls[k] + (zl[k] - ls[k]) * i / gap[k]
            if not has[k] and i == 1:
                v, r = zi - p, zli - lk
            else:
                v, r = m * v + (1 - m) * (zi - p), m * r + (1 - m) * (zli - lk)
            p, lk = zi, zli
        np.testing.assert_allclose(v2[k], v)
        assert r2[k] == pytest.approx(r)
        np.testing.assert_allclose(p2[k], z[k])


def test_camera_motion_medians():
    z = np.array([[10.0, 0], [12, 1], [30, 2], [11, 0]])
    pred = np.zeros((4, 2))
    pos = np.ones((4, 2))
    res, flow = motion.camera_motion(z, pred, pos, 3)
    np.testing.assert_allclose(res, [11.5, 0.5])  # medians, not means (a mover at 30)
    np.testing.assert_allclose(flow, [10.5, -0.5])
    assert motion.camera_motion(z, pred, pos, 5) is None
    np.testing.assert_allclose(motion.compensate(np.zeros((2, 2)), np.array([True, False]), res, flow),
                               [[11.5, 0.5], [10.5, -0.5]])


def _pan(cmc, step3):
    """A, B, C (20x10: gate 0.5 size = 7.1 px) and D (10x10: 5 px) move +2 px/frame; in frame
    2 everything moves +8 and D is not detected; in frame 3 everything moves step3 again."""
    tr = Tracker(cfg(gate=dict(centre=0.5), motion=dict(momentum=0.5, cmc_min_tracks=cmc)))
    for t, (abc, d) in enumerate([(0, 0), (2, 2), (10, None), (10 + step3, 10 + step3)]):
        objs = [(10 + abc, 5, 1, 20, 10), (45 + abc, 5, 1, 20, 10), (80 + abc, 5, 1, 20, 10)]
        if d is not None:
            objs.append((10 + d, 30, 1, 10, 10))
        out = tr.update(frame(objs), frame=t)
    return tr, out.ids.tolist()


def test_camera_motion_moves_an_unmatched_track_with_the_others():
    # frame 2: residual of A, B, C = 6 px, so D (unmatched) moves 6 px: predicted for frame 3
    # at 16.5 + 6 + 2 * 2 = 26.5. Pan (+8): A, B, C (v = 5) are 3 px short -> D moves 3 more,
    # to 29.5, and its detection at 32.5 is inside 5 px: found in the compensated stage
    tr, ids = _pan(3, 8)
    assert ids == [1001, 1002, 1003, 1004]
    assert tr.last_stages["compensated"] == [(3, 1004)]
    # without camera motion D is predicted at 20.5, 12 px off
    assert _pan(0, 8)[1] == [1001, 1002, 1003, 1005]
    # a one-frame jolt (+2 in frame 3): D, still at its frame-2 compensated prediction
    # 26.5, is found in the first stage
    assert _pan(3, 2)[1] == [1001, 1002, 1003, 1004]
    assert _pan(4, 8)[1] == [1001, 1002, 1003, 1005]  # only 3 tracks give the estimate


def test_new_tracks_start_with_the_flow():
    # A, B, C move +4, then +8 (flow median (8, 0)); D appears in frame 2 and is born with
    # velocity (8, 0); in frame 3 it is found 8 px further inside a 0.5-size gate
    tr = Tracker(cfg(gate=dict(centre=0.5, new=0.5), motion=dict(momentum=0.5, cmc_min_tracks=3)))
    tr.update(frame([(10, 5, 1, 10, 10), (40, 5, 1, 10, 10), (80, 5, 1, 10, 10)]))
    tr.update(frame([(14, 5, 1, 10, 10), (44, 5, 1, 10, 10), (84, 5, 1, 10, 10)]))
    tr.update(frame([(22, 5, 1, 10, 10), (52, 5, 1, 10, 10), (92, 5, 1, 10, 10), (10, 30, 1, 10, 10)]))
    T = tr.tracks
    k = int(np.flatnonzero(T.track_id == 1004)[0])
    assert T.has_vel[k] and T.vel[k].tolist() == [8.0, 0.0]
    out = tr.update(frame([(30, 5, 1, 10, 10), (60, 5, 1, 10, 10), (100, 5, 1, 10, 10), (18, 30, 1, 10, 10)]))
    assert out.ids.tolist() == [1001, 1002, 1003, 1004]


def test_predict_centres_and_live_ids():
    tr = Tracker(cfg(motion=dict(momentum=0.5)))
    tr.update(frame([(10, 20, 1, 10, 10)]), frame=0)
    tr.update(frame([(14, 20, 1, 10, 10)]), frame=1)
    tr.update(frame([]), frame=2)
    assert tr.live_ids() == {1001}
    np.testing.assert_allclose(tr.predict_centres([1001, 1999], 2)[1001], [[18.5 + 8, 24.5], [18.5 + 12, 24.5]])
    assert 1999 not in tr.predict_centres([1999], 2)
