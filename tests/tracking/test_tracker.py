"""Rules of the tracker, each pinned on tiny hand-built frames with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from motskit.data.containers import Detections
from motskit.tracking import ClassParams, Tracker, TrackerConfig, load_tracker_config
from motskit.tracking import association as A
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


def cfg(**kw) -> TrackerConfig:
    """Geometry-only config: every pair in the gate is a candidate (threshold below 0)."""
    base = dict(emb_scale=1.0, emb_offset=0.0, iou_weight=1.0, threshold=-1.0)
    base.update(kw)
    return TrackerConfig(car=ClassParams(**base), pedestrian=ClassParams(**base))


def ids_of(out):
    return out.ids.tolist()


# ---- gating ---------------------------------------------------------------------------


@pytest.mark.parametrize("shift,same", [(9, True), (10, True), (11, False), (30, False)])
def test_centre_of_mass_gate_is_size_normalised(shift, same):
    # 10x10 square: size sqrt(100) = 10; gate_base 1 -> limit 10 px for a 1-frame gap
    tr = Tracker(cfg(gate=True, gate_base=1.0, gate_growth=0.0))
    a = tr.update(frame([(20, 20, 1)]))
    b = tr.update(frame([(20 + shift, 20, 1)]))
    assert ids_of(a) == [1001]
    assert ids_of(b) == ([1001] if same else [1002])


def test_without_gate_a_far_detection_takes_the_track():
    tr = Tracker(cfg(gate=False))
    tr.update(frame([(5, 20, 1)]))
    assert ids_of(tr.update(frame([(100, 40, 1)]))) == [1001]


@pytest.mark.parametrize("gap,d,same", [(1, 18, False), (3, 18, True), (5, 29, True), (5, 31, False)])
def test_gate_grows_with_frames_since_last_seen(gap, d, same):
    # limit = size * (gate_base + gate_growth * (gap - 1)) = 10 * (1 + 0.5 * (gap - 1)):
    # 10 px at gap 1, 20 px at gap 3, 30 px at gap 5
    tr = Tracker(cfg(gate=True, gate_base=1.0, gate_growth=0.5))
    tr.update(frame([(10, 20, 1)]), frame=0)
    out = tr.update(frame([(10 + d, 20, 1)]), frame=gap)
    assert ids_of(out) == ([1001] if same else [1002])


def test_area_ratio_gate():
    tr = Tracker(cfg(gate=True, gate_base=3.0, gate_growth=0.0, gate_max_area_ratio=2.0))
    tr.update(frame([(10, 10, 1, 1.0, 10, 10)]))
    # 10x10 -> 10x25: ratio 2.5 > 2, rejected although the centres are close
    assert ids_of(tr.update(frame([(10, 10, 1, 1.0, 10, 25)]))) == [1002]


def test_motion_prediction_refinds_object_after_occlusion():
    # moves 8 px/frame; gate 0.5 * size = 5 px around the prediction (10 px while a track has
    # been seen once and has no velocity yet)
    def run(motion):
        tr = Tracker(cfg(gate=True, gate_base=0.5, gate_new=1.0, gate_growth=0.0, motion=motion,
                         iou_motion=motion))
        outs = [tr.update(frame([(10 + 8 * t, 20, 1)]), frame=t) for t in range(3)]
        # occluded in frames 3, 4, 5; back at frame 6 where constant velocity puts it
        outs.append(tr.update(frame([(10 + 8 * 6, 20, 1)]), frame=6))
        return [o.ids.tolist() for o in outs]

    # without motion the track is lost at frame 2 (8 px > 5 px) and never found again
    assert run(False) == [[1001], [1001], [1002], [1003]]
    assert run(True) == [[1001], [1001], [1001], [1001]]


def test_velocity_estimate_and_prediction():
    p = ClassParams(motion=True, iou_motion=True, velocity_momentum=0.5)
    tr = Tracker(TrackerConfig(car=p, pedestrian=p))
    tr.update(frame([(10, 20, 1)]), frame=0)
    tr.update(frame([(14, 20, 1)]), frame=1)  # v = (4, 0) (first estimate taken as is)
    tr.update(frame([(22, 20, 1)]), frame=2)  # v_new = (8, 0); EMA 0.5 -> (6, 0)
    (track,) = tr.tracks
    np.testing.assert_allclose(track.velocity, [6.0, 0.0])
    c, size, shift = track.predict(4, p)  # 2 frames ahead
    np.testing.assert_allclose(c, [22 + 4.5 + 12, 24.5])
    assert size == pytest.approx(10.0)
    assert shift.tolist() == [12, 0]


@pytest.mark.parametrize("birth_flow,same", [(3, True), (4, False), (0, False)])
def test_birth_flow_new_track_starts_with_the_median_image_motion(birth_flow, same):
    # A, B, C (10x10, y=5) move +4, +4, +1 in frame 1 and +8, +8, +2 in frame 2 (median
    # (8, 0); the mean would be 6); D appears in frame 2 and moves +8 in frame 3 with the pan.
    # Gate 0.5 size = 5 px, also for tracks seen once: D is found in frame 3 only if it was
    # born with the flow (8, 0) as velocity, which needs >= birth_flow matched tracks seen in
    # the previous frame (A, B, C: 3)
    tr = Tracker(cfg(gate=True, gate_base=0.5, gate_new=0.5, gate_growth=0.0, motion=True, iou_motion=True,
                     birth_flow=birth_flow))
    tr.update(frame([(10, 5, 1), (40, 5, 1), (80, 5, 1)]))
    tr.update(frame([(14, 5, 1), (44, 5, 1), (81, 5, 1)]))
    tr.update(frame([(22, 5, 1), (52, 5, 1), (83, 5, 1), (10, 30, 1)]))
    (d,) = [x for x in tr.tracks if x.track_id == 1004]
    assert d.velocity == ((8.0, 0.0) if birth_flow == 3 else None)
    out = tr.update(frame([(30, 5, 1), (60, 5, 1), (85, 5, 1), (18, 30, 1)]))
    assert ids_of(out) == [1001, 1002, 1003, 1004 if same else 1005]


@pytest.mark.parametrize("fallback,d_step,a_stops,ids", [
    (False, 0, False, [1001, 1002, 1003, 1005]),  # D born with the flow (8, 0) but parked: 8 px off
    (True, 0, False, [1001, 1002, 1003, 1004]),   # flow_fallback: its unmoved position is in the gate
    (True, 8, False, [1001, 1002, 1003, 1004]),   # a D that moves with the flow is still found
    (True, 8, True, [1002, 1003, 1004, 1005]),    # A (seen 3 times: its own velocity) gets no fallback
])
def test_flow_fallback_gates_a_track_seen_once_at_its_last_position_too(fallback, d_step, a_stops, ids):
    # A, B, C (10x10) move +4, then +8, +8 px/frame (velocity EMA 4, 6, 7); D (10x10) appears in
    # frame 2 and is born with that frame's flow (8, 0) as velocity; in frame 3 it moves by
    # d_step. Gate 0.5 size = 5 px. If A stops dead in frame 3 it is 6 px from its prediction
    tr = Tracker(cfg(gate=True, gate_base=0.5, gate_new=0.5, gate_growth=0.0, motion=True, iou_motion=True,
                     birth_flow=3, flow_fallback=fallback))
    tr.update(frame([(10, 5, 1), (40, 5, 1), (80, 5, 1)]))
    tr.update(frame([(14, 5, 1), (44, 5, 1), (84, 5, 1)]))
    tr.update(frame([(22, 5, 1), (52, 5, 1), (92, 5, 1), (10, 30, 1)]))
    (d,) = [x for x in tr.tracks if x.track_id == 1004]
    assert d.velocity == (8.0, 0.0) and d.hits == 1
    out = tr.update(frame([(22 if a_stops else 30, 5, 1), (60, 5, 1), (100, 5, 1), (10 + d_step, 30, 1)]))
    assert sorted(ids_of(out)) == ids


def test_birth_flow_counts_only_tracks_seen_in_the_previous_frame():
    # B is matched after a 2-frame gap: its displacement is not a one-frame flow sample, so
    # only A and C count (2 < birth_flow 3) and the new track D gets no velocity
    tr = Tracker(cfg(gate=True, gate_base=1.0, gate_growth=0.0, motion=True, birth_flow=3))
    tr.update(frame([(10, 5, 1), (40, 5, 1), (70, 5, 1)]), frame=0)
    tr.update(frame([(12, 5, 1), (72, 5, 1)]), frame=1)
    tr.update(frame([(14, 5, 1), (44, 5, 1), (74, 5, 1), (10, 30, 1)]), frame=2)
    (d,) = [x for x in tr.tracks if x.track_id == 1004]
    assert d.velocity is None
    tr.update(frame([(16, 5, 1), (46, 5, 1), (76, 5, 1), (50, 30, 1)]), frame=3)
    (e,) = [x for x in tr.tracks if x.track_id == 1005]  # now all three count: median (2, 0)
    assert e.velocity == (2.0, 0.0)


@pytest.mark.parametrize("pan,coast_flow,gain,same", [
    (True, 3, 1.0, True),    # the camera's new motion persists: velocity takes the residual
    (True, 3, 0.0, False),   # ... a position-only correction falls 6 px short (gate 5 px)
    (True, 0, 1.0, False),   # off: D is predicted where its old velocity puts it, 12 px off
    (True, 4, 1.0, False),   # only 3 matched tracks were seen in the previous frame
    (False, 3, 0.0, True),   # a one-frame jolt: only the position moves
    (False, 3, 1.0, False),  # ... carrying it into the velocity overshoots by 6 px
])
def test_coast_flow_moves_unmatched_tracks_with_the_camera(pan, coast_flow, gain, same):
    # A, B, C (20x10: gate 0.5 size = 7.1 px) and D (10x10: gate 5 px) move +2 px/frame; in
    # frame 2 everything moves +8 (6 px beyond every prediction) and D is not detected. In
    # frame 3 everything moves +8 again (pan) or +2 (jolt). D's prediction for frame 3: with
    # coast_flow, shifted by the matched tracks' median residual (6, 0) and, with gain 1, its
    # velocity 2 + 6 = 8 px/frame
    tr = Tracker(cfg(gate=True, gate_base=0.5, gate_new=0.5, gate_growth=0.0, motion=True, iou_motion=True,
                     coast_flow=coast_flow, coast_flow_velocity=gain))
    step3 = 8 if pan else 2
    for t, (abc, d) in enumerate([(0, 0), (2, 2), (10, None), (10 + step3, 10 + step3)]):
        objs = [(10 + abc, 5, 1, 1.0, 20, 10), (45 + abc, 5, 1, 1.0, 20, 10), (80 + abc, 5, 1, 1.0, 20, 10)]
        if d is not None:
            objs.append((10 + d, 30, 1))
        out = tr.update(frame(objs), frame=t)
    assert ids_of(out) == [1001, 1002, 1003, 1004 if same else 1005]


def test_coast_flow_offset_keeps_earlier_predictions():
    # the coast correction at frame t must not change what the track predicts for frame t itself
    p = ClassParams(motion=True, iou_motion=True, velocity_momentum=0.5)
    tr = Tracker(TrackerConfig(car=p, pedestrian=p))
    tr.update(frame([(10, 20, 1)]), frame=0)
    tr.update(frame([(14, 20, 1)]), frame=1)  # v = (4, 0), last seen at frame 1
    (track,) = tr.tracks
    track.coast(3, (6.0, -2.0), 1.0)  # unmatched at frame 3, camera moved (6, -2) beyond
    np.testing.assert_allclose(track.velocity, [10.0, -2.0])
    np.testing.assert_allclose(track.predict(3, p)[0], [14 + 2 * 4 + 6 + 4.5, 24.5 - 2])
    np.testing.assert_allclose(track.predict(5, p)[0], [14 + 2 * 4 + 6 + 2 * 10 + 4.5, 24.5 - 2 - 4])


# ---- mask IoU -------------------------------------------------------------------------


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


# ---- similarity and presets -------------------------------------------------------------


def test_pointtrack_preset_similarity_hand_computed():
    p = load_tracker_config("pointtrack").car
    iou = np.array([[1 / 3]])
    dist = np.array([[2.0]])
    want = 1.0091 * (8.8102 - 2.0) + 0.74 / 3  # = 7.118734...
    assert A.similarity(p, iou, dist, None)[0, 0] == pytest.approx(want, abs=1e-12)
    ped = load_tracker_config("pointtrack").pedestrian
    assert A.similarity(ped, iou, dist, None)[0, 0] == pytest.approx(1.3438 * (9.4471 - 2.0) + 0.54 / 3)


@pytest.mark.parametrize("delta,matched", [(-0.01, True), (0.01, False)])
def test_pointtrack_preset_threshold_boundary(delta, matched):
    # det shifted 5 px from the track's 10x10 mask: IoU = 50/150 = 1/3. The pair is accepted
    # iff 1.0091 * (8.8102 - D) + 0.74/3 > 0.8166, i.e. D < D* = 8.8102 - (0.8166 - 0.74/3)/1.0091
    d_star = 8.8102 - (0.8166 - 0.74 / 3) / 1.0091
    e0 = np.zeros((1, 4))
    e1 = np.array([[d_star + delta, 0, 0, 0]])
    tr = Tracker(load_tracker_config("pointtrack"))
    tr.update(frame([(20, 20, 1)], emb=e0))
    out = tr.update(frame([(25, 20, 1)], emb=e1))
    assert ids_of(out) == ([1001] if matched else [1002])


def test_paper_preset_is_pointtrack_rule_divided_by_s():
    pt, pa = load_tracker_config("pointtrack"), load_tracker_config("paper")
    for a, b in ((pt.car, pa.car), (pt.pedestrian, pa.pedestrian)):
        assert b.iou_weight == pytest.approx(a.iou_weight / a.emb_scale)
        assert b.threshold == pytest.approx(a.threshold / a.emb_scale - a.emb_offset)
        assert b.gate and not a.gate
    assert pa.car.iou_weight == pytest.approx(0.733, abs=1e-3)
    assert pa.car.threshold == pytest.approx(-8.001, abs=1e-3)
    assert pa.pedestrian.iou_weight == pytest.approx(0.402, abs=1e-3)
    assert pa.pedestrian.threshold == pytest.approx(-9.090, abs=1e-3)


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


@pytest.mark.parametrize("limit,ids", [(0.0, [1001, 1002]), (0.05, [1001, 1003]), (0.3, [1001, 1002])])
def test_cost_limit_in_the_tracker_without_embeddings(limit, ids):
    # 10x10 squares A (x=10) and B (x=40); in frame 1 A stays and B is replaced by a square
    # at x=65: 25 px = 2.5 sizes from B, inside the 3-size gate, IoU 0, so its similarity is
    # IoU - 0.1 * 2.5 = -0.25 (cost 0.25): taken without a limit or with a limit above 0.25
    tr = Tracker(cfg(gate=True, gate_base=3.0, gate_growth=0.0, centre_weight=0.1, cost_limit=limit))
    tr.update(frame([(10, 5, 1), (40, 5, 1)]))
    assert ids_of(tr.update(frame([(10, 5, 1), (65, 5, 1)]))) == ids


# ---- classes, lifecycle, ids -----------------------------------------------------------


def test_classes_never_share_tracks_and_ids_are_kitti_style():
    tr = Tracker(cfg(gate=True, gate_base=1.0, gate_growth=0.0))
    a = tr.update(frame([(20, 20, 1), (60, 20, 2)]))
    assert ids_of(a) == [1001, 2001]
    # swap classes at the same places: a pedestrian never takes the car's track (and the
    # 40 px move is outside each class's own gate), so both get new ids of their class
    b = tr.update(frame([(20, 20, 2), (60, 20, 1)]))
    assert ids_of(b) == [2002, 1002]


def test_ignore_class_is_never_tracked():
    tr = Tracker(cfg())
    out = tr.update(frame([(20, 20, 10), (60, 20, 1)]))
    assert ids_of(out) == [1001] and out.classes.tolist() == [1]


def test_birth_score_and_match_score():
    tr = Tracker(cfg(birth_score=0.5, gate=True, gate_base=1.0))
    assert len(tr.update(frame([(20, 20, 1, 0.4)]))) == 0  # too weak to start a track
    assert ids_of(tr.update(frame([(20, 20, 1, 0.6)]))) == [1001]
    assert ids_of(tr.update(frame([(21, 20, 1, 0.3)]))) == [1001]  # weak, but continues a track
    tr = Tracker(cfg(match_score=0.5, gate=True))
    tr.update(frame([(20, 20, 1, 0.9)]))
    assert len(tr.update(frame([(20, 20, 1, 0.4)]))) == 0  # ignored altogether


def test_min_hits_delays_report_and_id():
    tr = Tracker(cfg(min_hits=2, gate=True))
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


def test_reidentification_after_gap_by_embedding():
    # two cars vanish for 5 frames and come back at each other's place: geometry says swap,
    # embeddings say who is who
    e = np.array([[0.0, 0.0], [5.0, 0.0]])
    tr = Tracker(load_tracker_config("pointtrack"))
    a = tr.update(frame([(10, 20, 1), (60, 20, 1)], emb=e), frame=0)
    b = tr.update(frame([(60, 20, 1), (10, 20, 1)], emb=e + 0.1), frame=6)
    assert ids_of(a) == [1001, 1002]
    assert ids_of(b) == [1001, 1002]  # the car at x=60 now is the first one
    # without embeddings the same frames keep positions (IoU wins)
    tr = Tracker(load_tracker_config("pointtrack"))
    tr.update(frame([(10, 20, 1), (60, 20, 1)]), frame=0)
    assert ids_of(tr.update(frame([(60, 20, 1), (10, 20, 1)]), frame=6)) == [1002, 1001]


def test_embedding_memory_is_an_ema():
    p = ClassParams(emb_momentum=0.8, emb_offset=5.0)  # sim = 5 - D + IoU > 0
    tr = Tracker(TrackerConfig(car=p, pedestrian=p))
    tr.update(frame([(20, 20, 1)], emb=[[1.0, 0.0]]))
    tr.update(frame([(20, 20, 1)], emb=[[0.0, 1.0]]))
    tr.update(frame([(20, 20, 1)], emb=[[0.0, 1.0]]))
    # 0.8 * (0.8 * e0 + 0.2 * e1) + 0.2 * e1 = (0.64, 0.36)
    assert len(tr.tracks) == 1
    np.testing.assert_allclose(tr.tracks[0].embedding, [0.64, 0.36])
    p0 = ClassParams(emb_momentum=0.0, emb_offset=5.0)
    tr = Tracker(TrackerConfig(car=p0, pedestrian=p0))
    tr.update(frame([(20, 20, 1)], emb=[[1.0, 0.0]]))
    tr.update(frame([(20, 20, 1)], emb=[[0.0, 1.0]]))
    np.testing.assert_allclose(tr.tracks[0].embedding, [0.0, 1.0])


def test_output_masks_are_disjoint_higher_score_wins():
    tr = Tracker(cfg())
    out = tr.update(frame([(20, 20, 1, 0.9), (25, 20, 1, 0.5)]))
    bm = out.get_bitmaps()
    assert ids_of(out) == [1001, 1002]
    assert not (bm[0] & bm[1]).any()
    assert bm[0].sum() == 100 and bm[1].sum() == 50


def test_make_id_unique_across_classes():
    assert make_id(1, 1) == 1001 and make_id(2, 999) == 2999
    ids = {make_id(c, n) for c in (1, 2) for n in range(1, 3000)}
    assert len(ids) == 2 * 2999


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
    tr2 = Tracker(conf)
    fresh = [tr2.update(f).ids.tolist() for f in frames]
    assert first == again == fresh
    assert any(len(x) for x in first)


def test_frames_must_increase():
    tr = Tracker(cfg())
    tr.update(frame([]), frame=3)
    with pytest.raises(ValueError, match="frames must increase"):
        tr.update(frame([]), frame=3)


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


@pytest.mark.parametrize("max_gap,gap,same", [(0, 1, False), (0, 3, False), (1, 1, False), (1, 3, True)])
def test_min_iou_and_its_gap_limit(max_gap, gap, same):
    # 12 px move of a 10x10 square: inside a 2-size gate but no overlap (IoU 0 < 0.01);
    # min_iou_max_gap=1 applies the overlap rule only to tracks seen in the previous frame
    tr = Tracker(cfg(gate=True, gate_base=2.0, gate_growth=0.0, min_iou=0.01, min_iou_max_gap=max_gap))
    tr.update(frame([(20, 20, 1)]), frame=0)
    out = tr.update(frame([(32, 20, 1)]), frame=gap)
    assert ids_of(out) == ([1001] if same else [1002])


# ---- embedding-aware rules (only when detections and tracks carry embeddings) -----------


def emb_cfg(**kw) -> TrackerConfig:
    """Gate 1 size, min IoU 0.01, keep-alive 3; embedding rules set by kw."""
    base = dict(emb_scale=1.0, emb_offset=0.0, iou_weight=1.0, threshold=-10.0, gate=True, gate_base=1.0,
                gate_growth=0.0, min_iou=0.01, keep_alive=3)
    base.update(kw)
    return TrackerConfig(car=ClassParams(**base), pedestrian=ClassParams(**base))


@pytest.mark.parametrize("d,same", [(0.9, True), (1.0, True), (1.1, False)])
def test_close_embedding_skips_gate_and_min_iou(d, same):
    # a 40 px jump of a 10x10 square: 4 sizes (gate 1) and IoU 0 (min_iou 0.01) -> only a
    # pair with D <= emb_close = 1 is a candidate
    tr = Tracker(emb_cfg(emb_close=1.0))
    tr.update(frame([(20, 20, 1)], emb=[[0.0, 0.0]]))
    out = tr.update(frame([(60, 20, 1)], emb=[[d, 0.0]]))
    assert ids_of(out) == ([1001] if same else [1002])


@pytest.mark.parametrize("gate_factor,same", [(0.0, True), (5.0, True), (3.0, False)])
def test_close_embedding_gate_factor(gate_factor, same):
    # 40 px = 4 sizes: inside 5x the gate, outside 3x; 0 means no gate for close pairs
    tr = Tracker(emb_cfg(emb_close=1.0, emb_close_gate=gate_factor, min_iou=0.0))
    tr.update(frame([(20, 20, 1)], emb=[[0.0, 0.0]]))
    assert ids_of(tr.update(frame([(60, 20, 1)], emb=[[0.5, 0.0]]))) == ([1001] if same else [1002])


def test_close_embedding_skips_area_ratio():
    # 10x10 -> 10x40 (ratio 4 > 2), same place: rejected geometrically, accepted when close
    for e1, same in (([0.2, 0.0], True), ([3.0, 0.0], False)):
        tr = Tracker(emb_cfg(emb_close=1.0, gate_base=5.0, gate_max_area_ratio=2.0, min_iou=0.0))
        tr.update(frame([(20, 10, 1, 1.0, 10, 10)], emb=[[0.0, 0.0]]))
        out = tr.update(frame([(20, 10, 1, 1.0, 10, 40)], emb=[e1]))
        assert ids_of(out) == ([1001] if same else [1002])


@pytest.mark.parametrize("d,same", [(1.9, True), (2.1, False)])
def test_emb_max_dist_vetoes_a_geometrically_perfect_pair(d, same):
    tr = Tracker(emb_cfg(emb_max_dist=2.0))
    tr.update(frame([(20, 20, 1)], emb=[[0.0, 0.0]]))
    assert ids_of(tr.update(frame([(20, 20, 1)], emb=[[d, 0.0]]))) == ([1001] if same else [1002])


def test_embedding_rules_do_nothing_without_embeddings():
    # the same 40 px jump without embeddings stays a new track, and an identical config
    # without the rules gives identical ids on a geometry-only sequence
    on = emb_cfg(emb_close=1.0, emb_max_dist=2.0, emb_cost_limit=1.0, reid_keep_alive=10)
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
    # keep_alive 3: up to gap 3 any candidate pair matches (here the same place, IoU 1);
    # beyond it, up to reid_keep_alive 10, only close pairs (D <= 1) re-identify the track
    tr = Tracker(emb_cfg(emb_close=1.0, reid_keep_alive=10))
    tr.update(frame([(20, 20, 1)], emb=[[0.0, 0.0]]), frame=0)
    for t in range(1, gap):
        tr.update(frame([], emb=None), frame=t)
    out = tr.update(frame([(20, 20, 1)], emb=[[d, 0.0]]), frame=gap)
    assert ids_of(out) == ([1001] if same else [1002])


def test_reid_tracks_are_not_kept_without_embeddings():
    tr = Tracker(emb_cfg(emb_close=1.0, reid_keep_alive=10))
    tr.update(frame([(20, 20, 1)]), frame=0)  # no embedding: geometry keep-alive 3
    out = tr.update(frame([(20, 20, 1)], emb=[[0.0, 0.0]]), frame=5)
    assert ids_of(out) == [1002]


def test_cost_limit_leaves_a_new_object_unmatched_instead_of_a_chain():
    # tracks A (emb (0.1, 0) after frame 1) and B (emb (1, 0), unseen since frame 0); at
    # frame 2 detections A' (emb (0.1, 0)) and a new object N (emb (0, 0.95)), far from both.
    # No gate, IoU weight 0, everything close: cost = D. Without a limit the Hungarian must
    # match both detections: A'->A + N->B = 0 + 1.379 beats 0.9 + 0.955, so N steals B.
    # With cost_limit 1.2, N->B (1.379) loses to leaving N and B unmatched (0.6 + 0.6), so
    # N starts a new track.
    ea, eb = [0.0, 0.0], [1.0, 0.0]
    en = [0.0, 0.95]  # |en - ea| = 0.95, |en - eb| = sqrt(1 + 0.9025) = 1.379
    for limit, want in ((0.0, [1001, 1002]), (1.2, [1001, 1003])):
        tr = Tracker(emb_cfg(gate=False, min_iou=0.0, iou_weight=0.0, emb_close=2.0, emb_cost_limit=limit))
        tr.update(frame([(10, 20, 1), (60, 20, 1)], emb=[ea, eb]), frame=0)
        tr.update(frame([(10, 20, 1)], emb=[[0.1, 0.0]]), frame=1)
        out = tr.update(frame([(10, 20, 1), (90, 40, 1)], emb=[[0.1, 0.0], en]), frame=2)
        assert ids_of(out) == want


def test_solve_cost_limit_hand_computed():
    sim = -np.array([[0.1, 0.9], [0.95, 1.5]])
    valid = np.ones((2, 2), dtype=bool)
    assert A.solve(sim, valid) == [(0, 0), (1, 1)]  # 0.1 + 1.5 = 1.6 < 0.9 + 0.95
    assert A.solve(sim, valid, cost_limit=1.2) == [(0, 0)]  # 1.5 > 1.2: (1, 1) stays open
    assert A.solve(sim, valid, cost_limit=2.0) == [(0, 0), (1, 1)]
    # the limit never admits invalid pairs
    assert A.solve(sim, np.array([[False, False], [False, True]]), cost_limit=5.0) == [(1, 1)]


@pytest.mark.parametrize("d,same", [(0.5, True), (1.5, False)])
def test_default_preset_lets_only_close_pairs_past_the_gate(d, same):
    # a car 10x10 jumping 40 px (4 sizes, no overlap) between consecutive frames: kept only
    # when appearance is close (D <= 1); D = 1.5 is allowed (< emb_max_dist 2) but must pass the gate
    tr = Tracker(load_tracker_config("default"))
    tr.update(frame([(20, 20, 1)], emb=[[0.0, 0.0]]), frame=0)
    out = tr.update(frame([(60, 20, 1)], emb=[[d, 0.0]]), frame=1)
    assert ids_of(out) == ([1001] if same else [1002])


def test_default_preset_embedding_rules_and_validation():
    p = load_tracker_config("default").car
    assert (p.emb_max_dist, p.emb_close, p.emb_cost_limit, p.reid_keep_alive) == (2.0, 1.0, 2.5, 60)
    assert p.reid_keep_alive > p.keep_alive
    with pytest.raises(ValueError, match="reid_keep_alive"):
        load_tracker_config("default", {"car": {"emb_close": 0.0}})
    with pytest.raises(ValueError, match="emb_cost_limit"):
        load_tracker_config("pointtrack", {"car": {"emb_cost_limit": -1.0}})


def test_coast_flow_validation():
    assert load_tracker_config("default").car.coast_flow == 3
    assert load_tracker_config("default").pedestrian.coast_flow == 0
    with pytest.raises(ValueError, match="coast_flow must be >= 0"):
        load_tracker_config("default", {"car": {"coast_flow": -1}})
    with pytest.raises(ValueError, match=r"coast_flow_velocity must be in \[0, 1\]"):
        load_tracker_config("default", {"car": {"coast_flow_velocity": 1.5}})
