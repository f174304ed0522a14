"""Offline stitching (motskit.tracking.stitch) on hand-built tracks with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from motskit.data.containers import Detections, Sequence
from motskit import config as cfgmod
from motskit.tracking import TrackerConfig, load_tracker_config
from motskit.app.associate import track_sequence
from motskit.tracking.stitch import links, observe, stitch, stitch_links

H, W = 80, 400


def square(x, y, s=10):
    m = np.zeros((H, W), dtype=bool)
    m[int(y):int(y) + s, int(x):int(x) + s] = True
    return m


def frames_of(tracks, n):
    """tracks: list of (id, cls, {t: (x, y)}) -> {t: Detections}."""
    out = {}
    for t in range(n):
        objs = [(i, c, p[t]) for i, c, p in tracks if t in p]
        if objs:
            out[t] = Detections.from_bitmaps(np.stack([square(*xy) for _, _, xy in objs]),
                                             [c for _, c, _ in objs], ids=[i for i, _, _ in objs])
    return out


def cfg(**kw) -> TrackerConfig:
    base = dict(max_gap=10, gate=1.0, growth=0.25, fit=5, area_ratio=2.0, min_flow=3)
    base.update(kw)
    return cfgmod.from_dict(TrackerConfig, {"stitch": base})


def moving(t0, t1, x0=50.0, vx=5.0, y=30.0, dx=0.0):
    return {t: (x0 + vx * t + dx, y) for t in range(t0, t1)}


def ids_at(frames, t):
    return sorted(int(i) for i in frames[t].ids)


@pytest.mark.parametrize("dx,joined", [(0.0, True), (8.0, True), (12.0, False), (60.0, False)])
def test_gap_is_bridged_only_where_both_extrapolations_agree(dx, joined):
    # A: frames 0-9, B: frames 14-21 on A's line displaced by dx px (same velocity): both
    # extrapolations miss by dx, so err = dx / size 10, against a gate of 1 size
    fr = frames_of([(1001, 1, moving(0, 10)), (1002, 1, moving(14, 22, dx=dx))], 22)
    out = stitch(fr, cfg(gate=1.0, growth=0.0), 22)
    assert ids_at(out, 15) == ([1001] if joined else [1002])
    assert ids_at(out, 5) == [1001]


def test_error_is_size_normalised_and_grows_with_the_gap():
    # displaced by 15 px: beyond 1 size (10 px) at a gap of 1 frame, within 1 + 0.25 * (5 - 1)
    # = 2 sizes at a gap of 5
    fr1 = frames_of([(1001, 1, moving(0, 10)), (1002, 1, moving(10, 18, dx=15.0))], 18)
    fr5 = frames_of([(1001, 1, moving(0, 10)), (1002, 1, moving(14, 22, dx=15.0))], 22)
    assert stitch_links(fr1, cfg(), 18) == {}
    assert stitch_links(fr5, cfg(), 22) == {1002: 1001}


def test_max_gap_classes_and_off():
    far = frames_of([(1001, 1, moving(0, 10)), (1002, 1, moving(21, 30))], 30)  # gap 12
    assert stitch_links(far, cfg(), 30) == {}
    assert stitch_links(far, cfg(max_gap=12), 30) == {1002: 1001}
    ped = frames_of([(1001, 1, moving(0, 10)), (2001, 2, moving(14, 22))], 22)
    assert stitch_links(ped, cfg(), 22) == {}  # a car never continues as a pedestrian
    near = frames_of([(1001, 1, moving(0, 10)), (1002, 1, moving(14, 22))], 22)
    assert stitch_links(near, cfg(max_gap=0), 22) == {}
    assert stitch(near, cfg(max_gap=0), 22) is near


def test_stitching_reads_no_masks_when_off_and_decodes_none_when_on(monkeypatch):
    import sys

    st = sys.modules["motskit.tracking.stitch"]  # the package exports the function under the same name
    read = []
    real = st.rle.crops
    monkeypatch.setattr(st.rle, "crops", lambda rles: read.append(len(rles)) or real(rles))
    mixed = frames_of([(1001, 1, moving(0, 10)), (1002, 1, moving(14, 22)), (2001, 2, moving(0, 22))], 22)
    assert stitch_links(mixed, cfg(max_gap=0), 22) == {} and read == []
    assert stitch_links(mixed, cfg(), 22) == {1002: 1001}
    assert sum(read) == 10 + 8 + 22  # centres and sizes from the RLEs' box crops
    assert not hasattr(st, "mk")  # no full-frame decode helper in the module at all


def test_links_from_lightweight_observations_equal_the_frames_path():
    # a streaming writer keeps only (class, frame, centre, size) per tracked mask
    fr = frames_of([(1001, 1, moving(0, 10)), (1002, 1, moving(14, 22, dx=6.0)), (2001, 2, moving(0, 9)),
                    (2002, 2, moving(11, 20, y=60.0))], 22)
    obs: dict = {}
    for t in sorted(fr):
        observe(obs, t, fr[t])
    assert all(len(o) == 4 and np.shape(o[2]) == (2,) for v in obs.values() for o in v)
    assert links(obs, cfg(), 22) == stitch_links(fr, cfg(), 22) == {1002: 1001}


def test_overlapping_tracks_are_never_joined_and_each_gets_one_partner():
    # B starts before A ends (both seen at frame 9): never one object
    ov = frames_of([(1001, 1, moving(0, 10)), (1002, 1, moving(9, 20))], 20)
    assert stitch_links(ov, cfg(), 20) == {}
    # two candidates for A's continuation: the one on A's line wins, the other stays
    two = frames_of([(1001, 1, moving(0, 10)), (1002, 1, moving(14, 22, dx=6.0)),
                     (1003, 1, moving(14, 22, dx=1.0, y=31.0))], 22)
    assert stitch_links(two, cfg(), 22) == {1003: 1001}


def test_chains_keep_the_earliest_id():
    fr = frames_of([(1001, 1, moving(0, 8)), (1002, 1, moving(11, 20)), (1003, 1, moving(24, 32))], 32)
    out = stitch(fr, cfg(), 32)
    assert {int(i) for t in out for i in out[t].ids} == {1001}


def test_velocity_comes_from_each_side():
    # A moves right at 5 px/frame; a track B that starts where A would be after the gap of 6
    # joins; a still one that starts where A was last seen does not: A's forward extrapolation
    # misses it by 30 px, B's backward one hits A, so the mean error is 1.5 sizes
    ahead = frames_of([(1001, 1, moving(0, 10)), (1002, 1, moving(15, 22))], 22)
    stay = frames_of([(1001, 1, moving(0, 10)), (1002, 1, {t: (50.0 + 5 * 9, 30.0) for t in range(15, 22)})], 22)
    c = cfg(gate=1.0, growth=0.0)
    assert stitch_links(ahead, c, 22) == {1002: 1001}
    assert stitch_links(stay, c, 22) == {}


def test_camera_motion_is_taken_out_by_the_flow_of_the_other_tracks():
    # the camera pans: from frame 10 on everything moves 6 px/frame to the left; A (a parked
    # car at x 200) is missed in frames 10-14 and comes back at 200 - 6 * 6 = 164 (frame 15);
    # three other parked cars seen throughout give the flow
    def parked(x, y):
        return {t: (x - 6.0 * max(0, t - 9), y) for t in range(0, 25)}

    others = [(1010 + k, 1, parked(250 + 50 * k, 60)) for k in range(3)]
    a = {t: (200.0, 10.0) for t in range(0, 10)}
    b = {t: (200.0 - 6.0 * (t - 9), 10.0) for t in range(15, 25)}
    fr = frames_of(others + [(1001, 1, a), (1002, 1, b)], 25)
    c = cfg(gate=1.0, growth=0.0, fit=5)
    assert stitch_links(fr, c, 25) == {1002: 1001}
    # without the flow, B's backward extrapolation (velocity -6) lands on A, but A's forward
    # one (velocity 0) misses B by 36 px: mean error 1.8 sizes
    assert stitch_links(fr, cfg(gate=1.0, growth=0.0, min_flow=0), 25) == {}


def test_area_ratio():
    fr = frames_of([(1001, 1, moving(0, 10))], 22)
    big = {t: Detections.from_bitmaps(square(50 + 5 * t, 30, 15)[None], [1], ids=[1002]) for t in range(14, 22)}
    fr.update(big)
    assert stitch_links(fr, cfg(gate=3.0), 22) == {}  # area x 2.25 > 2
    assert stitch_links(fr, cfg(gate=3.0, area_ratio=3.0), 22) == {1002: 1001}


def test_track_sequence_stitches_only_offline():
    # an object missed for 6 frames that comes back beyond the online gate (it sped up):
    # online two ids, offline one
    pos = {t: (20.0 + 4 * t, 30.0) for t in range(0, 12)}
    pos.update({t: (20.0 + 4 * 11 + 9 * (t - 11), 30.0) for t in range(18, 30)})
    dets = {t: Detections.from_bitmaps(square(*pos[t])[None], [1], scores=[0.9]) for t in pos}
    seq = Sequence("s", H, W, dets, 30)
    base = load_tracker_config("default")
    online = track_sequence(seq, base, offline=False)
    assert len({int(i) for d in online.values() for i in d.ids}) == 2
    c = load_tracker_config("default", overrides={"stitch": {"max_gap": 10, "gate": 2.0}})
    offline = track_sequence(seq, c)
    assert {int(i) for d in offline.values() for i in d.ids} == {1001}


def test_validation():
    with pytest.raises(ValueError, match="stitch.area_ratio"):
        load_tracker_config("default", overrides={"stitch": {"area_ratio": 0.5}})
    with pytest.raises(ValueError, match="stitch.fit"):
        load_tracker_config("default", overrides={"stitch": {"fit": 0}})
