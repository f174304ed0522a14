"""Small hand-built cases whose metrics are worked out by hand (in the comments), each also
checked number by number against TrackEval run on the same files. Images are 20x40;
masks are rectangles (x0, y0, x1, y1), so every IoU below is exactly 1 unless stated."""

from __future__ import annotations

import math

import pytest

from motskit.eval import evaluate

H, W = 20, 40
CAR_BOX = (0, 0, 10, 10)


def case_switch_after_gap_no_output(b):
    # GT car in frames 0-4; tracker id 1 in 0-1, nothing at all in frame 2, id 2 in 3-4.
    # IDS 1. TrackEval skips a frame without tracker masks before resetting the tracked
    # state, so the gap does not count as a fragment: Frag 0.
    g = b.seq("s", 5)
    for t in range(5):
        g.add("s", t, 1001, 1, *CAR_BOX)
    rb = b.__class__(H, W).seq("s", 5)
    for t in (0, 1, 3, 4):
        rb.add("s", t, 1 if t < 2 else 2, 1, *CAR_BOX)
    # IDF1: best id covers 2 of 5 GT, 4 tracker dets -> 2*2/(5+4); AssA: each id M=2, 2/(5+2-2)
    exp = dict(TP=4, FN=1, FP=0, IDS=1, Frag=0, MT=0, PT=1, ML=0, MOTSA=0.6, sMOTSA=0.6, MOTSP=1.0,
               Recall=0.8, Precision=1.0, IDF1=4 / 9, DetA=0.8, AssA=0.4, HOTA=math.sqrt(0.32), LocA=1.0)
    return g.sequences(), rb.sequences(), {"car": exp}


def case_switch_after_gap_with_fp(b):
    # As above, plus an unrelated car FP in frame 2: now frame 2 is evaluated and the GT
    # track is untracked there -> two untracked->tracked transitions -> Frag 1.
    g = b.seq("s", 5)
    for t in range(5):
        g.add("s", t, 1001, 1, *CAR_BOX)
    rb = b.__class__(H, W).seq("s", 5)
    for t in (0, 1, 3, 4):
        rb.add("s", t, 1 if t < 2 else 2, 1, *CAR_BOX)
    rb.add("s", 2, 3, 1, 20, 0, 30, 10)
    exp = dict(TP=4, FN=1, FP=1, IDS=1, Frag=1, MOTSA=(4 - 1 - 1) / 5, Precision=0.8,
               IDF1=2 * 2 / (5 + 5), DetA=4 / 6, AssA=0.4, HOTA=math.sqrt(4 / 6 * 0.4))
    return g.sequences(), rb.sequences(), {"car": exp}


def case_switch_without_gap(b):
    # GT car frames 0-3; tracker id 1 in 0-1, id 2 in 2-3: IDS 1, Frag 0 (never untracked).
    g = b.seq("s", 4)
    rb = b.__class__(H, W).seq("s", 4)
    for t in range(4):
        g.add("s", t, 1001, 1, *CAR_BOX)
        rb.add("s", t, 1 if t < 2 else 2, 1, *CAR_BOX)
    exp = dict(TP=4, FN=0, FP=0, IDS=1, Frag=0, MT=1, MOTSA=0.75, sMOTSA=0.75, IDF1=0.5,
               DetA=1.0, AssA=0.5, HOTA=math.sqrt(0.5))
    return g.sequences(), rb.sequences(), {"car": exp}


def case_fp_inside_ignore(b):
    # Ignore region x 20-40. A car and a pedestrian output wholly inside it are removed
    # before every metric: no FP, and the pedestrian class has nothing at all.
    g = b.seq("s", 2)
    rb = b.__class__(H, W).seq("s", 2)
    for t in range(2):
        g.add("s", t, 10000, 10, 20, 0, 40, 20)
        g.add("s", t, 1001, 1, *CAR_BOX)
        rb.add("s", t, 1, 1, *CAR_BOX)
        rb.add("s", t, 2, 1, 22, 2, 30, 10)
        rb.add("s", t, 3, 2, 32, 2, 38, 10)
    car = dict(TP=2, FP=0, FN=0, MOTSA=1.0, sMOTSA=1.0, HOTA=1.0, IDF1=1.0)
    ped = dict(TP=0, FP=0, FN=0, MOTSA=0.0, HOTA=0.0, IDF1=0.0, LocA=1.0)
    return g.sequences(), rb.sequences(), {"car": car, "pedestrian": ped}


def case_partial_ignore(b):
    # Unmatched 10-px car masks overlapping the ignore region (x >= 20) by IoA 0.5, 0.4
    # and 0.6: only IoA > 0.5 is removed, so two FPs remain.
    g = b.seq("s", 1)
    g.add("s", 0, 10000, 10, 20, 0, 40, 20)
    g.add("s", 0, 1001, 1, *CAR_BOX)
    rb = b.__class__(H, W).seq("s", 1)
    rb.add("s", 0, 1, 1, *CAR_BOX)
    rb.add("s", 0, 2, 1, 15, 12, 25, 13)  # 5/10 inside
    rb.add("s", 0, 3, 1, 16, 15, 26, 16)  # 6/10 inside -> removed
    rb.add("s", 0, 4, 1, 14, 17, 24, 18)  # 4/10 inside
    exp = dict(TP=1, FP=2, FN=0, MOTSA=-1.0, Precision=1 / 3, DetA=1 / 3, AssA=1.0, HOTA=math.sqrt(1 / 3),
               IDF1=2 / 4)
    return g.sequences(), rb.sequences(), {"car": exp}


def case_class_confusion(b):
    # A GT car output (perfectly) as a pedestrian for 3 frames: car FN 3, pedestrian FP 3.
    # No GT pedestrians: TrackEval divides by max(1, 0), so combined pedestrian MOTSA is -3.
    g = b.seq("s", 3)
    rb = b.__class__(H, W).seq("s", 3)
    for t in range(3):
        g.add("s", t, 1001, 1, *CAR_BOX)
        rb.add("s", t, 7, 2, *CAR_BOX)
    car = dict(TP=0, FN=3, FP=0, ML=1, MOTSA=0.0, Recall=0.0, HOTA=0.0, IDF1=0.0)
    ped = dict(TP=0, FN=0, FP=3, MOTSA=-3.0, sMOTSA=-3.0, Precision=0.0, HOTA=0.0, IDF1=0.0)
    return g.sequences(), rb.sequences(), {"car": car, "pedestrian": ped}


def case_empty_frames(b):
    # GT car in frames 0, 1, 3 (frames 2 and 4 empty); tracker matches it and adds a FP in
    # frame 4. Frame 2 has neither GT nor output: skipped, the track is not broken (Frag 0).
    g = b.seq("s", 5)
    rb = b.__class__(H, W).seq("s", 5)
    for t in (0, 1, 3):
        g.add("s", t, 1001, 1, *CAR_BOX)
        rb.add("s", t, 1, 1, *CAR_BOX)
    rb.add("s", 4, 2, 1, 20, 0, 30, 10)
    exp = dict(TP=3, FP=1, FN=0, IDS=0, Frag=0, MT=1, MOTSA=2 / 3, Precision=0.75, IDF1=6 / 7,
               DetA=0.75, AssA=1.0, HOTA=math.sqrt(0.75))
    return g.sequences(), rb.sequences(), {"car": exp}


def case_empty_sequences(b):
    # 'a': a car matched in 2 frames; 'b': no GT and no output at all; 'c': a GT car in 2
    # frames and an empty result. Combined: TP 2, FN 2; AssA only from 'a' (weighted by TP).
    g = b.seq("a", 2).seq("b", 3).seq("c", 2)
    rb = b.__class__(H, W).seq("a", 2).seq("b", 3).seq("c", 2)
    for t in range(2):
        g.add("a", t, 1001, 1, *CAR_BOX)
        rb.add("a", t, 1, 1, *CAR_BOX)
        g.add("c", t, 1001, 1, *CAR_BOX)
    exp = dict(TP=2, FN=2, FP=0, MT=1, ML=1, MOTSA=0.5, Recall=0.5, DetA=0.5, AssA=1.0,
               HOTA=math.sqrt(0.5), IDF1=2 * 2 / (4 + 2))
    return g.sequences(), rb.sequences(), {"car": exp}


CASES = [case_switch_after_gap_no_output, case_switch_after_gap_with_fp, case_switch_without_gap,
         case_fp_inside_ignore, case_partial_ignore, case_class_confusion, case_empty_frames,
         case_empty_sequences]


@pytest.mark.parametrize("case", CASES, ids=lambda f: f.__name__[5:])
def test_hand_case(case, builder, compare_with_trackeval):
    gt, res, expected = case(builder(H, W))
    rep = evaluate(gt, res)
    for cls, exp in expected.items():
        for k, v in exp.items():
            assert rep.combined[cls][k] == pytest.approx(v, abs=1e-12), (cls, k, rep.combined[cls][k], v)
    compare_with_trackeval(gt, res, rep)


def test_empty_sequence_per_sequence_rows(builder):
    gt, res, _ = case_empty_sequences(builder(H, W))
    rep = evaluate(gt, res)
    b, c = rep.per_sequence["b"]["car"], rep.per_sequence["c"]["car"]
    assert (b["TP"], b["FP"], b["FN"], b["MOTSA"], b["HOTA"]) == (0, 0, 0, 0.0, 0.0)
    assert (c["TP"], c["FN"], c["ML"], c["Recall"]) == (0, 2, 1, 0.0)
    # the pedestrian class is empty everywhere
    assert rep.combined["pedestrian"]["TP"] == 0 and rep.combined["pedestrian"]["MOTSA"] == 0.0


def test_class_confusion_per_sequence_uses_trackeval_early_return(builder):
    # per sequence, TrackEval returns early for a class without GT: MOTSA stays 0 there
    gt, res, _ = case_class_confusion(builder(H, W))
    rep = evaluate(gt, res)
    assert rep.per_sequence["s"]["pedestrian"]["MOTSA"] == 0.0
    assert rep.per_sequence["s"]["pedestrian"]["FP"] == 3
