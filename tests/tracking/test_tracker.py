"""Rules of the tracker, each pinned on tiny hand-built frames with known answers: every
association stage, every state transition, the presets, the embedding rules."""

from __future__ import annotations

import numpy as np
import pytest

from motskit import config as cfgmod
from motskit.data.containers import Detections
from motskit.tracking import Tracker, TrackerConfig, load_tracker_config
from motskit.tracking import association as A
from motskit.tracking import stages as S
from motskit.tracking.config import leaf_count
from motskit.tracking.track import State, transition
from motskit.tracking.tracker import make_id

H, W = 60, 120


def box_mask(x, y, w=10, h=10):
    m = np.zeros((H, W), dtype=bool)
    m[y:y + h, x:x + w] = True
    return m


def frame(objs, emb=None):
    """objs: list of (x, y, cls[, score[, w, h]])."""
    if not objs:
        return Detections.empty(H, W)
    bms, cls, sc = [], [], []
    for o in objs:
        x, y, c = o[:3]
        s = o[3] if len(o) > 3 else 1.0
        w, h = (o[4], o[5]) if len(o) > 5 else (10, 10)
        bms.append(box_mask(x, y, w, h))
        cls.append(c)
        sc.append(s)
    e = None if emb is None else np.asarray(emb, dtype=np.float32)
    return Detections.from_bitmaps(np.stack(bms), cls, scores=sc, embeddings=e)


def cfg(**sections) -> TrackerConfig:
    """Geometry-only config, similarity IoU - 1 > -1 for both classes (every gated pair is a
    candidate); sections: nested overrides, e.g. gate=dict(centre=1.0)."""
    sim = dict(emb_scale=1.0, emb_offset=0.0, iou_weight=1.0, threshold=-1.0)
    data = {"car": dict(sim), "pedestrian": dict(sim)}
    data = cfgmod._deep_update(data, sections)
    return cfgmod.from_dict(TrackerConfig, data)


def ids_of(out):
    return out.ids.tolist()


def track_of(tr, tid):
    T = tr.tracks
    (k,) = np.flatnonzero(T.track_id == tid)
    return k


# ---- config -------------------------------------------------------------------------------


def test_config_is_small_and_every_field_has_bounds():
    import dataclasses

    assert leaf_count(TrackerConfig) <= 30  # online rules, both classes (stitch has its own)

    def walk(obj):
        for f in dataclasses.fields(obj):
            v = getattr(obj, f.name)
            if dataclasses.is_dataclass(v):
                walk(v)
            elif not isinstance(v, bool):
                assert "bounds" in f.metadata, f.name
    walk(TrackerConfig())
    with pytest.raises(ValueError, match="gate.area_ratio"):
        load_tracker_config("default", {"gate": {"area_ratio": 0.5}})
    with pytest.raises(ValueError, match="lifecycle.birth_score"):
        load_tracker_config("default", {"lifecycle": {"birth_score": 1.5}})
    with pytest.raises(ValueError, match="motion.momentum"):
        load_tracker_config("default", {"motion": {"momentum": -0.1}})
    with pytest.raises(ValueError, match="lifecycle.min_hits"):
        load_tracker_config("default", {"lifecycle": {"min_hits": 0}})


# ---- states ---------------------------------------------------------------------------------


@pytest.mark.parametrize("state,matched,hits,unseen,want", [
    (State.TENTATIVE, True, 2, 0, State.ACTIVE),     # confirmed at min_hits 2
    (State.TENTATIVE, True, 1, 0, State.TENTATIVE),  # a birth below min_hits
    (State.TENTATIVE, False, 1, 1, State.REMOVED),   # a tentative track that misses a frame
    (State.ACTIVE, True, 5, 0, State.ACTIVE),
    (State.ACTIVE, False, 5, 1, State.LOST),
    (State.LOST, False, 5, 2, State.LOST),           # unseen 2 < horizon 3
    (State.LOST, False, 5, 3, State.REMOVED),        # ... not at 3
    (State.LOST, True, 6, 0, State.ACTIVE),
])
def test_transition_table(state, matched, hits, unseen, want):
    got = transition(np.array([state], np.int8), np.array([matched]), np.array([hits]), np.array([unseen]),
                     np.array([3]), min_hits=2)
    assert got.tolist() == [want]


def test_states_through_the_tracker():
    tr = Tracker(cfg(gate=dict(centre=1.0), lifecycle=dict(keep_alive=2, min_hits=2)))
    assert len(tr.update(frame([(20, 20, 1)]), frame=0)) == 0
    assert tr.tracks.state.tolist() == [State.TENTATIVE] and tr.tracks.track_id.tolist() == [-1]
    assert ids_of(tr.update(frame([(21, 20, 1)]), frame=1)) == [1001]
    assert tr.tracks.state.tolist() == [State.ACTIVE]
    tr.update(frame([]), frame=2)
    assert tr.tracks.state.tolist() == [State.LOST]
    tr.update(frame([]), frame=3)  # unseen 2 = keep_alive: removed
    assert len(tr.tracks) == 0


def test_min_hits_delays_report_and_id():
    tr = Tracker(cfg(gate=dict(centre=1.0), lifecycle=dict(min_hits=2)))
    assert len(tr.update(frame([(20, 20, 1), (80, 20, 1)]))) == 0
    out = tr.update(frame([(21, 20, 1)]))  # the second one vanished: its tentative track dies
    assert ids_of(out) == [1001]
    assert len(tr.tracks) == 1


@pytest.mark.parametrize("gap,same", [(30, True), (31, False)])
def test_keep_alive(gap, same):
    # PointTrack: tracks with last frame >= t - keep_alive are matchable
    tr = Tracker(load_tracker_config("pointtrack"))
    tr.update(frame([(20, 20, 1)]), frame=0)
    for t in range(1, gap):
        tr.update(frame([]), frame=t)
    out = tr.update(frame([(20, 20, 1)]), frame=gap)
    assert ids_of(out) == ([1001] if same else [1002])


@pytest.mark.parametrize("hits,keep_alive,gap,same", [(1, 10, 2, True), (1, 10, 3, False), (3, 10, 5, True),
                                                     (3, 10, 6, False), (3, 4, 4, True), (3, 4, 5, False)])
def test_lost_per_hit_shortens_the_memory_of_tracks_seen_little(hits, keep_alive, gap, same):
    # lost_per_hit 1.5: a track seen once is kept ceil(1.5) = 2 frames, seen 3 times ceil(4.5) = 5,
    # never more than keep_alive
    tr = Tracker(cfg(gate=dict(centre=1.0), lifecycle=dict(keep_alive=keep_alive, lost_per_hit=1.5)))
    for t in range(hits):
        tr.update(frame([(20, 20, 1)]), frame=t)
    for t in range(hits, hits - 1 + gap):
        tr.update(frame([]), frame=t)
    out = tr.update(frame([(20, 20, 1)]), frame=hits - 1 + gap)
    assert ids_of(out) == ([1001] if same else [1002])


# ---- stages ---------------------------------------------------------------------------------


def test_stage_list_of_each_preset():
    names = lambda n, c: [s.name for s in S.enabled(load_tracker_config(n), c)]  # noqa: E731
    for c in (1, 2):
        assert names("pointtrack", c) == names("paper", c) == ["confident"]
    for c in (1, 2):
        assert names("default", c) == ["confident", "compensated", "low-score", "recovery"]
    assert [s.name for s in S.enabled(cfg(car=dict(recovery=1.0)), 1)] == ["confident", "recovery"]
    assert [s.name for s in S.enabled(cfg(car=dict(recovery=1.0)), 2)] == ["confident"]


@pytest.mark.parametrize("shift,same", [(9, True), (10, True), (11, False), (30, False)])
def test_centre_of_mass_gate_is_size_normalised(shift, same):
    # 10x10 square: size sqrt(100) = 10; gate 1 -> limit 10 px for a 1-frame gap
    tr = Tracker(cfg(gate=dict(centre=1.0)))
    a = tr.update(frame([(20, 20, 1)]))
    b = tr.update(frame([(20 + shift, 20, 1)]))
    assert ids_of(a) == [1001]
    assert ids_of(b) == ([1001] if same else [1002])


def test_without_gate_a_far_detection_takes_the_track():
    tr = Tracker(cfg())
    tr.update(frame([(5, 20, 1)]))
    assert ids_of(tr.update(frame([(100, 40, 1)]))) == [1001]


@pytest.mark.parametrize("d,same", [(14, True), (16, False)])
def test_gate_new_applies_to_tracks_without_a_velocity(d, same):
    # seen once: 1.5 sizes; the same move of a track with a velocity (seen twice, at rest)
    # faces 1 size
    tr = Tracker(cfg(gate=dict(centre=1.0, new=1.5), motion=dict(predict=True)))
    tr.update(frame([(20, 20, 1)]))
    assert ids_of(tr.update(frame([(20 + d, 20, 1)]))) == ([1001] if same else [1002])
    tr = Tracker(cfg(gate=dict(centre=1.0, new=1.5), motion=dict(predict=True)))
    tr.update(frame([(20, 20, 1)]))
    tr.update(frame([(20, 20, 1)]))
    assert ids_of(tr.update(frame([(34, 20, 1)]))) == [1002]


def test_area_ratio_gate_against_the_predicted_size():
    tr = Tracker(cfg(gate=dict(centre=3.0, area_ratio=2.0)))
    tr.update(frame([(10, 10, 1, 1.0, 10, 10)]))
    # 10x10 -> 10x25: ratio 2.5 > 2, rejected although the centres are close
    assert ids_of(tr.update(frame([(10, 10, 1, 1.0, 10, 25)]))) == [1002]
    tr = Tracker(cfg(gate=dict(centre=3.0, area_ratio=2.0)))
    tr.update(frame([(10, 10, 1, 1.0, 10, 10)]))
    assert ids_of(tr.update(frame([(10, 10, 1, 1.0, 10, 19)]))) == [1001]


def test_low_score_stage_comes_after_the_confident_one_and_never_births():
    # birth_score 0.5: tracks A (x=20) and B (x=60). In frame 1 a confident detection at
    # x=26 (IoU with A 0.25) and a weak one at x=21 (IoU with A 0.82) compete for A, and a
    # weak one at x=62 sits on B. In stages the confident one takes A first; the weak one at
    # x=62 continues B; the weak one at x=21 is left and starts nothing. In one stage the
    # Hungarian method would give A to the weak x=21 (larger total)
    c = cfg(gate=dict(centre=2.0), lifecycle=dict(birth_score=0.5))
    tr = Tracker(c)
    tr.update(frame([(20, 20, 1), (60, 20, 1)]))
    out = tr.update(frame([(26, 20, 1, 0.9), (21, 20, 1, 0.3), (62, 20, 1, 0.3)]))
    assert ids_of(out) == [1001, 1002]
    assert tr.last_stages["confident"] == [(0, 1001)]
    assert tr.last_stages["low-score"] == [(2, 1002)]
    one = Tracker(cfg(gate=dict(centre=2.0)))  # birth_score 0: a single stage
    one.update(frame([(20, 20, 1), (60, 20, 1)]))
    assert ids_of(one.update(frame([(26, 20, 1, 0.9), (21, 20, 1, 0.3), (62, 20, 1, 0.3)]))) == [1003, 1001, 1002]
    # a weak detection alone starts nothing, and continues a track
    tr = Tracker(c)
    assert len(tr.update(frame([(20, 20, 1, 0.4)]))) == 0
    assert ids_of(tr.update(frame([(20, 20, 1, 0.6)]))) == [1001]
    assert ids_of(tr.update(frame([(21, 20, 1, 0.3)]))) == [1001]


@pytest.mark.parametrize("recovery,ids", [(0.0, [1002]), (1.0, [1001])])
def test_recovery_stage_looks_for_a_track_at_its_last_observation(recovery, ids):
    # a track moving +8 px/frame stops dead behind an occluder: back at frame 4 where it was
    # last seen (frame 2), 16 px from its prediction (gate 1 size): only recovery finds it
    c = cfg(gate=dict(centre=1.0), car=dict(recovery=recovery), motion=dict(predict=True, momentum=0.5))
    tr = Tracker(c)
    for t in range(3):
        tr.update(frame([(10 + 8 * t, 20, 1)]), frame=t)
    out = tr.update(frame([(26, 20, 1)]), frame=4)
    assert ids_of(out) == ids
    if recovery:
        assert tr.last_stages["recovery"] == [(0, 1001)] and tr.last_stages["confident"] == []


@pytest.mark.parametrize("cls,x,recovered", [(1, 23, True), (1, 19, False), (2, 19, True), (2, 15, False)])
def test_default_recovery_gate_is_per_class(cls, x, recovered):
    # the stop behind an occluder as above, with the default preset, back x - 26 px from where
    # it was last seen and >= 19 px from its prediction (42; gate 0.8 size): only the recovery
    # stage can find it, within 0.5 size (5 px) for cars and 1 size (10 px) for pedestrians
    tr = Tracker(load_tracker_config("default"))
    for t in range(3):
        tr.update(frame([(10 + 8 * t, 20, cls)]), frame=t)
    first = make_id(cls, 1)
    out = tr.update(frame([(x, 20, cls)]), frame=4)
    assert ids_of(out) == ([first] if recovered else [make_id(cls, 2)])


def test_classes_never_share_tracks_and_ids_are_kitti_style():
    tr = Tracker(cfg(gate=dict(centre=1.0)))
    a = tr.update(frame([(20, 20, 1), (60, 20, 2)]))
    assert ids_of(a) == [1001, 2001]
    b = tr.update(frame([(20, 20, 2), (60, 20, 1)]))
    assert ids_of(b) == [2002, 1002]


# ---- similarity and presets -------------------------------------------------------------------


def _one_pair_sim(preset, cls, iou_shift, d):
    c = load_tracker_config(preset)
    dd = S.Dets([np.ones((10, 10), bool)], np.array([[iou_shift, 0, iou_shift + 10, 10]]), np.array([100]),
                np.array([[iou_shift + 4.5, 4.5]]), np.ones(1), np.array([[d, 0.0]]))
    r = S.Refs(np.array([[4.5, 4.5]]), np.array([10.0]), np.zeros((1, 2), np.int64), np.array([1]),
               np.array([False]), [np.ones((10, 10), bool)], np.array([[0, 0, 10, 10]]), np.array([100]),
               [np.zeros(2)])
    return S.cost(S.STAGES[0], c, cls, dd, r)[0][0, 0]


def test_pointtrack_preset_similarity_hand_computed():
    # 5 px shift of a 10x10 square: IoU 50 / 150 = 1/3; D = 2
    assert _one_pair_sim("pointtrack", 1, 5, 2.0) == pytest.approx(1.0091 * (8.8102 - 2.0) + 0.74 / 3, abs=1e-12)
    assert _one_pair_sim("pointtrack", 2, 5, 2.0) == pytest.approx(1.3438 * (9.4471 - 2.0) + 0.54 / 3, abs=1e-12)


@pytest.mark.parametrize("delta,matched", [(-0.01, True), (0.01, False)])
def test_pointtrack_preset_threshold_boundary(delta, matched):
    # accepted iff 1.0091 * (8.8102 - D) + 0.74/3 > 0.8166
    d_star = 8.8102 - (0.8166 - 0.74 / 3) / 1.0091
    tr = Tracker(load_tracker_config("pointtrack"))
    tr.update(frame([(20, 20, 1)], emb=np.zeros((1, 4))))
    out = tr.update(frame([(25, 20, 1)], emb=np.array([[d_star + delta, 0, 0, 0]])))
    assert ids_of(out) == ([1001] if matched else [1002])


def test_pointtrack_preset_values():
    c = load_tracker_config("pointtrack")
    assert (c.car.emb_scale, c.car.emb_offset, c.car.iou_weight, c.car.threshold) == (1.0091, 8.8102, 0.74, 0.8166)
    p = c.pedestrian
    assert (p.emb_scale, p.emb_offset, p.iou_weight, p.threshold) == (1.3438, 9.4471, 0.54, 0.4799)
    assert c.lifecycle.keep_alive == 30 and c.gate.centre == 0 and not c.motion.predict
    assert c.lifecycle.birth_score == 0 and c.appearance.momentum == 0 and c.lifecycle.min_hits == 1
    assert c.stitch.max_gap == 0


def test_paper_preset_is_pointtrack_rule_divided_by_s():
    pt, pa = load_tracker_config("pointtrack"), load_tracker_config("paper")
    for a, b in ((pt.car, pa.car), (pt.pedestrian, pa.pedestrian)):
        assert b.iou_weight == pytest.approx(a.iou_weight / a.emb_scale)
        assert b.threshold == pytest.approx(a.threshold / a.emb_scale - a.emb_offset)
    assert pa.gate.centre == 1.0 and pa.car.recovery == pa.pedestrian.recovery == 0 and not pa.motion.predict
    assert pa.car.iou_weight == pytest.approx(0.733, abs=1e-3)
    assert pa.car.threshold == pytest.approx(-8.001, abs=1e-3)
    assert pa.pedestrian.iou_weight == pytest.approx(0.402, abs=1e-3)
    assert pa.pedestrian.threshold == pytest.approx(-9.090, abs=1e-3)


def test_reidentification_after_gap_by_embedding():
    e = np.array([[0.0, 0.0], [5.0, 0.0]])
    tr = Tracker(load_tracker_config("pointtrack"))
    a = tr.update(frame([(10, 20, 1), (60, 20, 1)], emb=e), frame=0)
    b = tr.update(frame([(60, 20, 1), (10, 20, 1)], emb=e + 0.1), frame=6)
    assert ids_of(a) == [1001, 1002]
    assert ids_of(b) == [1001, 1002]
    tr = Tracker(load_tracker_config("pointtrack"))
    tr.update(frame([(10, 20, 1), (60, 20, 1)]), frame=0)
    assert ids_of(tr.update(frame([(60, 20, 1), (10, 20, 1)]), frame=6)) == [1002, 1001]


def test_embedding_memory_is_an_ema():
    c = cfg(car=dict(emb_offset=5.0), appearance=dict(momentum=0.8))
    tr = Tracker(c)
    tr.update(frame([(20, 20, 1)], emb=[[1.0, 0.0]]))
    tr.update(frame([(20, 20, 1)], emb=[[0.0, 1.0]]))
    tr.update(frame([(20, 20, 1)], emb=[[0.0, 1.0]]))
    # 0.8 * (0.8 * e0 + 0.2 * e1) + 0.2 * e1 = (0.64, 0.36)
    assert len(tr.tracks) == 1
    np.testing.assert_allclose(tr.tracks.emb[0], [0.64, 0.36])
    tr = Tracker(cfg(car=dict(emb_offset=5.0)))
    tr.update(frame([(20, 20, 1)], emb=[[1.0, 0.0]]))
    tr.update(frame([(20, 20, 1)], emb=[[0.0, 1.0]]))
    np.testing.assert_allclose(tr.tracks.emb[0], [0.0, 1.0])


def test_has_emb_column_follows_the_embeddings():
    """Tracks.has_emb (the horizon reads it) is emb[k] is not None after births, updates and
    removals, also for a track born without an embedding that later gets one."""
    tr = Tracker(cfg(gate=dict(centre=1.0), lifecycle=dict(keep_alive=2)))
    seq = [frame([(20, 20, 1), (60, 20, 1)]), frame([(20, 20, 1), (60, 20, 1), (20, 40, 1)], emb=[[1.0, 0.0]] * 3),
           frame([(20, 40, 1)], emb=[[0.0, 1.0]]), frame([]), frame([(20, 40, 1), (100, 40, 1)]), frame([]), frame([])]
    seen = []
    for k, f in enumerate(seq):
        tr.update(f)
        T = tr.tracks
        assert T.has_emb.tolist() == [e is not None for e in T.emb], k
        seen.append(sorted(set(T.has_emb.tolist())))
    assert seen[:2] == [[False], [True]] and seen[4] == [False, True]  # births without, updates with, a mix


def test_tracks_columns_through_growth_keep_and_replacement():
    """Tracks' columns (views of buffers with spare rows) hold the rows appended past the
    initial capacity, compacted by keep, and a column replaced by a whole array."""
    from motskit.tracking.track import Tracks

    T = Tracks(capacity=2)
    want = []
    for t in range(4):  # 3 tracks a frame: grows 2 -> 4 -> 8 -> 16
        n = 3
        xy = np.arange(t * 10, t * 10 + n * 2, dtype=np.float64).reshape(n, 2)
        rows = T.add(1 + t % 2, t, [np.ones((2, 2), bool)] * n, np.full((n, 4), t), np.full(n, 4 + t), xy, None,
                     vel=None if t % 2 else np.array([0.5, -0.5]))
        assert rows.tolist() == list(range(3 * t, 3 * t + 3))
        want += [(1 + t % 2, t, tuple(p), t % 2 == 0) for p in xy.tolist()]
    got = list(zip(T.cls.tolist(), T.last_frame.tolist(), map(tuple, T.pos.tolist()), T.has_vel.tolist()))
    assert got == want and len(T) == 12 and len(T.crops) == len(T.emb) == 12
    assert T.vel[T.has_vel].tolist() == [[0.5, -0.5]] * 6 and not T.vel[~T.has_vel].any()
    T.state = np.arange(12, dtype=np.int8) % 3  # replaced from outside
    keep = np.arange(12) % 4 != 1
    T.keep(keep)
    assert T.state.tolist() == [(k % 3) for k in range(12) if k % 4 != 1]
    assert list(zip(T.cls.tolist(), T.last_frame.tolist())) == [w[:2] for w, k in zip(want, keep) if k]
    T.keep(np.array([True] * 8 + [False]))  # into the other buffers and back
    T.add(2, 9, [np.ones((1, 1), bool)], np.zeros((1, 4)), np.array([1]), np.array([[1.0, 2.0]]), None)
    assert T.state.tolist() == [(k % 3) for k in range(12) if k % 4 != 1][:8] + [0]
    assert T.pos[-1].tolist() == [1.0, 2.0] and T.last_frame[-1] == 9 and T.hits.tolist() == [1] * 9
    T.hits = T.hits + 1  # replaced, then a row appended within the capacity (no keep between)
    T.add(1, 10, [np.ones((1, 1), bool)], np.zeros((1, 4)), np.ones(1), np.zeros((1, 2)), None)
    assert T.hits.tolist() == [2] * 9 + [1] and T.last_frame[-2:].tolist() == [9, 10]
    for bad in (np.array([0, 2]), np.array([-1]), np.ones(3, bool)):  # only a mask of every track
        with pytest.raises(ValueError, match="bool mask of 10 tracks"):
            T.keep(bad)
    assert len(T) == 10 and T.last_frame[-1] == 10  # left as it was


def test_deterministic_and_reset():
    rng = np.random.default_rng(3)
    frames = []
    for t in range(25):
        objs = [(int(rng.integers(0, W - 12)), int(rng.integers(0, H - 12)), int(rng.choice([1, 2])),
                 float(rng.random())) for _ in range(int(rng.integers(0, 6)))]
        frames.append(frame(objs))
    conf = load_tracker_config("default")
    tr = Tracker(conf)
    first = [tr.update(f).ids.tolist() for f in frames]
    tr.reset()
    again = [tr.update(f).ids.tolist() for f in frames]
    fresh = [Tracker(conf).update(f).ids.tolist() for f in frames[:1]]
    assert first == again and fresh == first[:1]
    assert any(len(x) for x in first)


# ---- embedding-aware rules (only when detections and tracks carry embeddings) -----------


def emb_cfg(**sections) -> TrackerConfig:
    """Gate 1 size, keep-alive 3, threshold -10; embedding rules by sections."""
    base = dict(car=dict(threshold=-10.0), pedestrian=dict(threshold=-10.0), gate=dict(centre=1.0),
                lifecycle=dict(keep_alive=3))
    return cfg(**cfgmod._deep_update(base, sections))


@pytest.mark.parametrize("d,same", [(0.9, True), (1.0, True), (1.1, False)])
def test_close_embedding_skips_the_centre_gate(d, same):
    tr = Tracker(emb_cfg(appearance=dict(close=1.0)))
    tr.update(frame([(20, 20, 1)], emb=[[0.0, 0.0]]))
    out = tr.update(frame([(60, 20, 1)], emb=[[d, 0.0]]))
    assert ids_of(out) == ([1001] if same else [1002])


def test_close_embedding_skips_area_ratio():
    for e1, same in (([0.2, 0.0], True), ([3.0, 0.0], False)):
        tr = Tracker(emb_cfg(appearance=dict(close=1.0), gate=dict(centre=5.0, area_ratio=2.0)))
        tr.update(frame([(20, 10, 1, 1.0, 10, 10)], emb=[[0.0, 0.0]]))
        out = tr.update(frame([(20, 10, 1, 1.0, 10, 40)], emb=[e1]))
        assert ids_of(out) == ([1001] if same else [1002])


@pytest.mark.parametrize("d,same", [(1.9, True), (2.1, False)])
def test_max_dist_vetoes_a_geometrically_perfect_pair(d, same):
    tr = Tracker(emb_cfg(appearance=dict(max_dist=2.0)))
    tr.update(frame([(20, 20, 1)], emb=[[0.0, 0.0]]))
    assert ids_of(tr.update(frame([(20, 20, 1)], emb=[[d, 0.0]]))) == ([1001] if same else [1002])


def test_embedding_rules_do_nothing_without_embeddings():
    on = emb_cfg(appearance=dict(close=1.0, max_dist=2.0, cost_limit=1.0, reid_keep_alive=10))
    tr = Tracker(on)
    tr.update(frame([(20, 20, 1)]))
    assert ids_of(tr.update(frame([(60, 20, 1)]))) == [1002]
    seq = [[(20, 20, 1), (50, 20, 1)], [(23, 20, 1), (47, 21, 1)], [], [], [], [], [(30, 20, 1)], [(33, 20, 1)]]
    a, b = Tracker(on), Tracker(emb_cfg())
    for objs in seq:
        assert ids_of(a.update(frame(objs))) == ids_of(b.update(frame(objs)))


@pytest.mark.parametrize("gap,d,same", [(3, 3.0, True), (5, 0.5, True), (5, 1.5, False), (10, 0.5, True),
                                        (11, 0.5, False)])
def test_reid_keep_alive(gap, d, same):
    # keep_alive 3: up to gap 3 any candidate pair matches; beyond it, up to
    # reid_keep_alive 10, only close pairs (D <= 1) re-identify the track
    tr = Tracker(emb_cfg(appearance=dict(close=1.0, reid_keep_alive=10)))
    tr.update(frame([(20, 20, 1)], emb=[[0.0, 0.0]]), frame=0)
    for t in range(1, gap):
        tr.update(frame([]), frame=t)
    out = tr.update(frame([(20, 20, 1)], emb=[[d, 0.0]]), frame=gap)
    assert ids_of(out) == ([1001] if same else [1002])


def test_reid_tracks_are_not_kept_without_embeddings():
    tr = Tracker(emb_cfg(appearance=dict(close=1.0, reid_keep_alive=10)))
    tr.update(frame([(20, 20, 1)]), frame=0)  # no embedding: geometry keep-alive 3
    out = tr.update(frame([(20, 20, 1)], emb=[[0.0, 0.0]]), frame=5)
    assert ids_of(out) == [1002]


def test_cost_limit_with_embeddings_leaves_a_new_object_unmatched_instead_of_a_chain():
    # cost = D (no gate, IoU weight 0, all close). Without a limit N steals B
    # (0 + 1.379 < 0.9 + 0.955); with limit 1.2, N->B loses to leaving both unmatched
    ea, eb = [0.0, 0.0], [1.0, 0.0]
    en = [0.0, 0.95]
    for limit, want in ((0.0, [1001, 1002]), (1.2, [1001, 1003])):
        tr = Tracker(emb_cfg(gate=dict(centre=0.0), car=dict(iou_weight=0.0),
                             appearance=dict(close=2.0, cost_limit=limit)))
        tr.update(frame([(10, 20, 1), (60, 20, 1)], emb=[ea, eb]), frame=0)
        tr.update(frame([(10, 20, 1)], emb=[[0.1, 0.0]]), frame=1)
        out = tr.update(frame([(10, 20, 1), (90, 40, 1)], emb=[[0.1, 0.0], en]), frame=2)
        assert ids_of(out) == want


@pytest.mark.parametrize("d,same", [(1.0, True), (1.6, False)])
def test_cost_limit_counts_the_iou_of_a_lone_pair(d, same):
    # one detection, one track, the same 10x10 square (IoU 1): cost D - 0.5 against the
    # limit 1.0, so the IoU decides (D 1.0 passes only with it; D 1.6 fails even with it)
    tr = Tracker(emb_cfg(car=dict(iou_weight=0.5), appearance=dict(cost_limit=1.0)))
    tr.update(frame([(20, 20, 1)], emb=[[0.0, 0.0]]))
    out = tr.update(frame([(20, 20, 1)], emb=[[d, 0.0]]))
    assert ids_of(out) == ([1001] if same else [1002])


def test_lazy_cost_matches_like_the_full_cost():
    """The stage match skips the IoU of lone pairs it cannot change; on random scenes with
    and without embeddings, thresholds that do and do not bind, its pairs equal the
    Hungarian solve of the full cost."""
    rng = np.random.default_rng(3)
    presets = [cfg(gate=dict(centre=1.5)), emb_cfg(car=dict(threshold=-0.6), appearance=dict(cost_limit=0.9)),
               emb_cfg(appearance=dict(close=0.5, max_dist=1.5, cost_limit=2.0)), load_tracker_config("pointtrack")]
    lone_seen = 0
    for trial in range(80):
        c = presets[trial % len(presets)]
        nd, nt = int(rng.integers(1, 7)), int(rng.integers(1, 7))
        xy_d, xy_t = rng.integers(0, 40, (nd, 2)), rng.integers(0, 40, (nt, 2))
        sq = [np.ones((10, 10), bool)] * 7
        d = S.Dets(sq[:nd], np.c_[xy_d, xy_d + 10], np.full(nd, 100), xy_d + 4.5, np.ones(nd),
                   rng.random((nd, 2)) * 2 if trial % 2 else None)
        r = S.Refs(xy_t + 4.5, np.full(nt, 10.0), rng.integers(-3, 4, (nt, 2)), np.ones(nt, np.int64),
                   np.ones(nt, bool), sq[:nt], np.c_[xy_t, xy_t + 10], np.full(nt, 100),
                   [e for e in rng.random((nt, 2)) * 2])
        sim, valid, limit = S.cost(S.STAGES[0], c, 1, d, r)
        lone_seen += int(A.alone(valid).sum())
        assert S.match(S.STAGES[0], c, 1, d, r) == A.solve(sim, valid, limit), trial
        # the first gates handed in (as the tracker does) give the same cost
        near = S.near(S.STAGES[0], c, 1, d.centres, r.centre, r.size, r.has_vel, r.gap)
        sim2, valid2, _ = S.cost(S.STAGES[0], c, 1, d, r, gates=near)
        assert np.array_equal(sim, sim2) and np.array_equal(valid, valid2), trial
    assert lone_seen >= 20  # the shortcut was exercised


@pytest.mark.parametrize("d,same", [(0.5, True), (1.5, False)])
def test_default_preset_lets_only_close_pairs_past_the_gate(d, same):
    tr = Tracker(load_tracker_config("default"))
    tr.update(frame([(20, 20, 1)], emb=[[0.0, 0.0]]), frame=0)
    out = tr.update(frame([(60, 20, 1)], emb=[[d, 0.0]]), frame=1)
    assert ids_of(out) == ([1001] if same else [1002])


# ---- building blocks ----------------------------------------------------------------------------


def _shift(m, dx, dy):
    out = np.zeros_like(m)
    out[max(dy, 0):H + min(dy, 0), max(dx, 0):W + min(dx, 0)] = m[max(-dy, 0):H - max(dy, 0),
                                                                  max(-dx, 0):W - max(dx, 0)]
    return out


def test_pairwise_iou_matches_pycocotools_with_shift():
    from motskit.data import masks as mk

    rng = np.random.default_rng(0)
    a = rng.random((5, H, W)) > 0.7
    b = np.zeros((4, H, W), dtype=bool)
    b[:, 10:50, 10:100] = rng.random((4, 40, 90)) > 0.6  # margin: shifts stay inside the image
    da = Detections.from_bitmaps(a, np.ones(5))
    ca, ba, aa, _ = A.frame_crops(a, mk.mask_boxes(a))
    cb, bb, ab, _ = A.frame_crops(b, mk.mask_boxes(b))
    shift = np.array([[0, 0], [3, -2], [-4, 5], [7, 0]])
    got = A.pairwise_iou(ca, ba, aa, cb, bb, ab, shift)
    moved = np.stack([_shift(b[j], *shift[j]) for j in range(4)])
    want = mk.rle_iou(da.get_rles(), mk.encode(moved))
    np.testing.assert_allclose(got, want, atol=1e-12)
    assert (got > 0).all()
    # candidates restrict the computation; the rest is 0
    cand = np.zeros((5, 4), bool)
    cand[1, 2] = True
    got2 = A.pairwise_iou(ca, ba, aa, cb, bb, ab, shift, candidates=cand)
    assert got2[1, 2] == pytest.approx(want[1, 2]) and np.count_nonzero(got2) == 1


def test_pairwise_iou_equals_full_frame_counts_bit_for_bit():
    """On crops: the float64 IoU of the full-frame pixel counts, to the bit, including boxes
    that do not meet (0) and candidates left out (0)."""
    rng = np.random.default_rng(4)
    a = np.zeros((6, H, W), bool)
    b = np.zeros((5, H, W), bool)
    for m in (a, b):
        for k in range(len(m)):
            x, y = rng.integers(8, W - 48), rng.integers(8, H - 38)
            m[k, y:y + int(rng.integers(3, 30)), x:x + int(rng.integers(3, 40))] = rng.random() > 0.2
            m[k, y, x] = True
    from motskit.data import masks as mk

    ca, ba, aa, _ = A.frame_crops(a, mk.mask_boxes(a))
    cb, bb, ab, _ = A.frame_crops(b, mk.mask_boxes(b))
    shift = rng.integers(-6, 7, (5, 2))
    moved = np.stack([_shift(b[j], *shift[j]) for j in range(5)])
    inter = (a[:, None] & moved[None]).sum((2, 3)).astype(np.float64)
    want = inter / np.maximum(a.sum((1, 2))[:, None] + moved.sum((1, 2))[None] - inter, 1)
    cand = rng.random((6, 5)) > 0.4
    for c, w in ((None, want), (cand, np.where(cand, want, 0.0))):
        got = A.pairwise_iou(ca, ba, aa, cb, bb, ab, shift, candidates=c)
        assert np.array_equal(got.view(np.int64), w.view(np.int64))
    assert (want > 0).any() and (want == 0).any()


def test_frame_crops_centres_are_centres_of_mass():
    m = np.zeros((1, H, W), dtype=bool)
    m[0, 10:14, 20:30] = True
    m[0, 30, 50] = True  # one far pixel pulls the centre
    from motskit.data import masks as mk

    _, boxes, areas, cen = A.frame_crops(m, mk.mask_boxes(m))
    ys, xs = np.nonzero(m[0])
    assert areas.tolist() == [41]
    np.testing.assert_allclose(cen[0], [xs.mean(), ys.mean()])
    assert boxes[0].tolist() == [20, 10, 51, 31]


def test_frame_crops_are_compact_copies():
    """Crops from bitmaps own their pixels (like the RLE path's): a new track does not hold a
    view of the caller's bitmaps, so a reused frame buffer cannot change it."""
    from motskit.data import masks as mk

    d = frame([(20, 20, 1, 1.0, 10, 12)])
    crops, _, _, _ = A.frame_crops(d.bitmaps, mk.mask_boxes(d.bitmaps))
    assert crops[0].flags.c_contiguous and not np.shares_memory(crops[0], d.bitmaps)
    tr = Tracker(cfg())
    tr.update(d)
    d.bitmaps[:] = False  # the caller reuses its buffer
    assert tr.tracks.crops[0].shape == (12, 10) and tr.tracks.crops[0].all()


def test_hungarian_beats_greedy():
    # greedy on the best pair (0.9) would leave a 0.1 pair; the optimum is 0.8 + 0.8
    sim = np.array([[0.9, 0.8], [0.8, 0.1]])
    assert sorted(A.solve(sim, np.ones((2, 2), bool))) == [(0, 1), (1, 0)]
    # invalid pairs are never returned, even when the assignment is forced through them
    assert A.solve(sim, np.array([[True, False], [False, False]])) == [(0, 0)]


def test_cost_limit_does_not_force_a_chain_of_poor_pairs():
    # rows = detections, columns = tracks. Good pairs (0,0), (1,1), (2,2) with sim 0.8; poor
    # valid pairs (0,3), (1,0), (2,1), (3,2) with sim 0. Without a cost limit the Hungarian
    # method matches every row, taking the chain of poor pairs (total 0) over the three good
    # pairs (total 2.4, one row unmatched); with a cost limit each row and column may stay
    # unmatched at cost limit / 2, and the good pairs win
    sim = np.array([[0.8, 0.0, 0.0, 0.0],
                    [0.0, 0.8, 0.0, 0.0],
                    [0.0, 0.0, 0.8, 0.0],
                    [0.0, 0.0, 0.0, 0.0]])
    valid = np.array([[True, False, False, True],
                      [True, True, False, False],
                      [False, True, True, False],
                      [False, False, True, False]])
    assert sorted(A.solve(sim, valid)) == [(0, 3), (1, 0), (2, 1), (3, 2)]
    assert sorted(A.solve(sim, valid, 0.05)) == [(0, 0), (1, 1), (2, 2)]
    # a lone pair is taken only if its cost -sim is below the limit
    assert A.solve(np.array([[-0.1]]), np.ones((1, 1), bool), 0.05) == []
    assert A.solve(np.array([[-0.01]]), np.ones((1, 1), bool), 0.05) == [(0, 0)]


def test_make_id_unique_across_classes():
    assert make_id(1, 1) == 1001 and make_id(2, 999) == 2999
    ids = {make_id(c, n) for c in (1, 2) for n in range(1, 3000)}
    assert len(ids) == 2 * 2999


def test_resolve_overlaps_equals_make_disjoint():
    from motskit.data import masks as mk

    rng = np.random.default_rng(5)
    bm = np.zeros((6, H, W), dtype=bool)
    for k in range(6):
        x, y = rng.integers(0, W - 30), rng.integers(0, H - 20)
        bm[k, y:y + int(rng.integers(5, 20)), x:x + int(rng.integers(5, 30))] = True
    bm[5] = bm[2]  # a duplicate: loses everything to the better-scored copy
    scores = np.array([0.5, 0.9, 0.7, 0.7, 0.1, 0.3])
    crops, boxes, _, _ = A.frame_crops(bm, mk.mask_boxes(bm))
    new = A.resolve_overlaps(crops, boxes, scores)
    want = mk.make_disjoint(bm, scores)
    for k in range(6):
        c = new.get(k, crops[k])
        got = np.zeros((H, W), dtype=bool)
        x0, y0, x1, y1 = boxes[k]
        got[y0:y1, x0:x1] = c
        np.testing.assert_array_equal(got, want[k])
    assert not new[5].any()


def test_solve_equals_the_assignment_of_the_whole_matrix():
    """The single-pair shortcut and the reduced problem give the pairs of one Hungarian solve
    over the whole (extended) cost matrix, invalid pairs dropped after it."""
    from scipy.optimize import linear_sum_assignment

    rng = np.random.default_rng(8)
    for trial in range(300):
        n, k = int(rng.integers(1, 9)), int(rng.integers(1, 9))
        sim = -rng.random((n, k)) * 2
        valid = rng.random((n, k)) < rng.choice([0.1, 0.3, 0.6])
        limit = float(rng.choice([0.0, 0.5, 1.5]))
        cost = np.where(valid, -sim, A.INVALID)
        if limit > 0:
            big = np.full((n + k, k + n), A.INVALID)
            big[:n, :k] = cost
            big[np.arange(n), k + np.arange(n)] = big[n + np.arange(k), np.arange(k)] = limit / 2
            big[n:, k:] = 0.0
            r, c = linear_sum_assignment(big)
        else:
            r, c = linear_sum_assignment(cost)
        want = sorted((i, j) for i, j in zip(r.tolist(), c.tolist()) if i < n and j < k and valid[i, j])
        assert sorted(A.solve(sim, valid, limit)) == want, trial


def test_solve_cost_limit_hand_computed():
    sim = -np.array([[0.1, 0.9], [0.95, 1.5]])
    valid = np.ones((2, 2), dtype=bool)
    assert A.solve(sim, valid) == [(0, 0), (1, 1)]  # 0.1 + 1.5 = 1.6 < 0.9 + 0.95
    assert A.solve(sim, valid, cost_limit=1.2) == [(0, 0)]  # 1.5 > 1.2: (1, 1) stays open
    assert A.solve(sim, valid, cost_limit=2.0) == [(0, 0), (1, 1)]
    # the limit never admits invalid pairs
    assert A.solve(sim, np.array([[False, False], [False, True]]), cost_limit=5.0) == [(1, 1)]


def test_frames_must_increase():
    tr = Tracker(cfg())
    tr.update(frame([]), frame=3)
    with pytest.raises(ValueError, match="frames must increase"):
        tr.update(frame([]), frame=3)


def test_output_masks_are_disjoint_higher_score_wins():
    tr = Tracker(cfg())
    out = tr.update(frame([(20, 20, 1, 0.9), (25, 20, 1, 0.5)]))
    bm = out.get_bitmaps()
    assert ids_of(out) == [1001, 1002]
    assert not (bm[0] & bm[1]).any()
    assert bm[0].sum() == 100 and bm[1].sum() == 50


def test_ignore_class_is_never_tracked():
    tr = Tracker(cfg())
    out = tr.update(frame([(20, 20, 10), (60, 20, 1)]))
    assert ids_of(out) == [1001] and out.classes.tolist() == [1]
