"""The hand-built edge-case set of spec §5 (kitti_mots_format_and_metrics.md), at 375x1242
with rectangular masks. Its TrackEval numbers are given in the spec's table; the fixture is
designed so TrackEval produces exactly them, and motskit must equal TrackEval run here.

Seq 0000 (6 frames), cars 200x100 px:
  A: frames 0-5, missed in frame 2, tracker id 1 before and 11 after (id switch after a gap),
     tracker masks shifted 3 px (IoU 197/203);
  B: frames 0-5, tracker id 2 up to frame 2 and 12 from frame 3 (switch without a gap),
     shifted 8 px (IoU 192/208);
  C: unannotated in frame 2 and not output there, shifted 5 px (IoU 195/205);
  frame 2: a car FP touching the ignore region (IoA 10/110 ~ 0.09) and a car FP elsewhere;
  frames 3, 4: a car output inside the ignore region (removed);
  pedestrian P: IoU 0.6 for frames 0-4 (40 px wide, shifted 10), exactly 0.5 in frame 5
  (60 px wide, shifted 20).
Seq 0001 (4 frames): pedestrians Q, R, perfectly segmented; Q is output as a car in frame 1,
  frame 3 has no output.
"""

from __future__ import annotations

import pytest

from motskit.eval import evaluate

H, W = 375, 1242


def build(builder):
    b = builder(H, W).seq("0000", 6).seq("0001", 4)
    for t in range(6):
        b.add("0000", t, 10000, 10, 1000, 20, 1200, 120)  # ignore region
        b.add("0000", t, 1001, 1, 50, 200, 250, 300)  # A
        b.add("0000", t, 1002, 1, 300, 200, 500, 300)  # B
        if t != 2:
            b.add("0000", t, 1003, 1, 550, 200, 750, 300)  # C
        if t < 5:
            b.add("0000", t, 2001, 2, 800, 150, 840, 350)  # P
        else:
            b.add("0000", t, 2001, 2, 800, 150, 860, 350)
    for t in range(4):
        b.add("0001", t, 2001, 2, 100, 100, 140, 300)
        b.add("0001", t, 2002, 2, 400, 100, 440, 300)
    gt = b.sequences()

    r = builder(H, W).seq("0000", 6).seq("0001", 4)
    for t in range(6):
        if t != 2:
            r.add("0000", t, 1 if t < 2 else 11, 1, 53, 200, 253, 300)
        r.add("0000", t, 2 if t < 3 else 12, 1, 308, 200, 508, 300)
        if t != 2:
            r.add("0000", t, 3, 1, 555, 200, 755, 300)
        if t < 5:
            r.add("0000", t, 5, 2, 810, 150, 850, 350)
        else:
            r.add("0000", t, 5, 2, 820, 150, 880, 350)
        if t in (3, 4):
            r.add("0000", t, 6, 1, 1050, 40, 1150, 100)  # inside the ignore region
    r.add("0000", 2, 7, 1, 900, 20, 1010, 120)  # touches the ignore region, IoA 0.09
    r.add("0000", 2, 8, 1, 50, 310, 150, 370)  # plain FP
    for t in range(3):
        r.add("0001", t, 21, 1 if t == 1 else 2, 100, 100, 140, 300)
        r.add("0001", t, 22, 2, 400, 100, 440, 300)
    return gt, r.sequences()


# spec §5, TrackEval rows (percent, rounded as printed there)
EXPECTED = {
    "car": dict(sMOTSA=59.7, MOTSA=64.7, MOTSP=94.7, TP=16, FP=3, FN=1, IDS=2, Frag=2,
                HOTA=70.31, DetA=77.81, AssA=63.97, IDF1=61.1),
    "pedestrian": dict(sMOTSA=60.7, MOTSA=78.6, MOTSP=77.3, TP=11, FP=0, FN=3, IDS=0, Frag=1,
                       HOTA=64.73, DetA=57.58, AssA=75.39, IDF1=88.0),
}


def _check_expected(report):
    for cls, exp in EXPECTED.items():
        got = report.combined[cls]
        for k, v in exp.items():
            if isinstance(v, int):
                assert got[k] == v, (cls, k, got[k])
            else:
                digits = len(str(v).split(".")[1])
                assert round(100 * got[k], digits) == pytest.approx(v), (cls, k, 100 * got[k])


def test_edge_set_hand_known_values(builder):
    gt, res = build(builder)
    rep = evaluate(gt, res)
    _check_expected(rep)
    car, ped = rep.combined["car"], rep.combined["pedestrian"]
    # MT/PT/ML: cars A 5/6, B 6/6, C 5/5 -> all MT; P 6/6 MT, Q 3/4 and R 3/4 -> PT
    assert (car["MT"], car["PT"], car["ML"]) == (3, 0, 0)
    assert (ped["MT"], ped["PT"], ped["ML"]) == (1, 2, 0)
    # exact fractions behind the rounded table
    assert car["MOTSA"] == pytest.approx(11 / 17)
    assert car["MOTSP"] == pytest.approx((5 * 197 / 203 + 6 * 192 / 208 + 5 * 195 / 205) / 16)
    assert ped["MOTSP"] == pytest.approx((5 * 0.6 + 0.5 + 5) / 11)
    assert car["IDF1"] == pytest.approx(11 / 18) and ped["IDF1"] == pytest.approx(22 / 25)
    # the mean row averages the class ratios and sums the counts
    assert rep.mean["HOTA"] == pytest.approx((car["HOTA"] + ped["HOTA"]) / 2)
    assert rep.mean["TP"] == 27


def test_edge_set_equals_trackeval(builder, compare_with_trackeval):
    gt, res = build(builder)
    rep = evaluate(gt, res)
    te = compare_with_trackeval(gt, res, rep)
    # TrackEval's own numbers reproduce the spec table too (the fixture is the right one)
    flat = {c: te["COMBINED_SEQ"][c] for c in EXPECTED}
    assert flat["car"]["CLEAR"]["Frag"] == 2 and flat["pedestrian"]["CLEAR"]["Frag"] == 1
    _check_expected(rep)
