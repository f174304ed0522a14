"""HOTA's global alignment score weights the per-frame matching: A(g, k) = M / (|g| + |k| - M).

A fixture where one tracker mask overlaps two GT masks in a frame, and the two candidate
pairs' alignment scores decide which GT it is matched to: the pair with the lower IoU but
the long shared history wins. Leaving out the `- M` in the denominator (or any other change
of the weighting) flips the choice and changes DetA / AssA / HOTA at most thresholds, so this
case pins the weighting against TrackEval and against the numbers worked out by hand.
"""

from __future__ import annotations

import math

from motskit.eval import evaluate

H, W = 20, 200


def case(b):
    # GT car 1: x 0..100 in frames 0-8; in frame 9 it has moved to x 84..133.
    # GT car 2: only in frame 9, x 0..84.
    # Tracker id 1: x 0..100 in frames 0-9 (on GT 1 in 0-8, mostly on GT 2 in frame 9).
    # Frame 9 IoUs: (GT 1, trk) = 16 / 133 ~ 0.12, (GT 2, trk) = 84 / 100 = 0.84.
    # TrackEval's per-frame alignment increments there: 0.12 / 0.96 = 0.125 and 0.875, so
    # M(1) = 9.125, M(2) = 0.875; A(1) = 9.125 / (10 + 10 - 9.125) = 0.839,
    # A(2) = 0.875 / (1 + 10 - 0.875) = 0.0864. Scores A * IoU: GT 1 0.101 > GT 2 0.0726:
    # the tracker mask is matched to GT 1 (IoU 0.12), kept only at alpha 0.05 and 0.10.
    # Without "- M": A(1) = 9.125 / 20 = 0.456, A(2) = 0.875 / 11 = 0.0795; scores 0.055 <
    # 0.067: matched to GT 2 at IoU 0.84, kept up to alpha 0.80.
    g = b(H, W).seq("s", 10)
    r = b(H, W).seq("s", 10)
    for t in range(9):
        g.add("s", t, 1001, 1, 0, 0, 100, 10)
    g.add("s", 9, 1001, 1, 84, 0, 133, 10)
    g.add("s", 9, 1002, 1, 0, 0, 84, 10)
    for t in range(10):
        r.add("s", t, 1, 1, 0, 0, 100, 10)
    return g.sequences(), r.sequences()


def expected():
    # 19 alphas; at 0.05 and 0.10 the frame-9 pair counts: TP 10, FN 1, FP 0, AssA 10/10;
    # at the other 17: TP 9, FN 2, FP 1, M = 9 -> A = 9 / 11, AssA 9/11.
    det = [10 / 11] * 2 + [9 / 12] * 17
    ass = [1.0] * 2 + [9 / 11] * 17
    loca = [(9 + 16 / 133) / 10] * 2 + [1.0] * 17
    hota = [math.sqrt(d * a) for d, a in zip(det, ass)]
    return {"DetA": sum(det) / 19, "AssA": sum(ass) / 19, "HOTA": sum(hota) / 19, "LocA": sum(loca) / 19}


def test_alignment_weighting_decides_match(builder, compare_with_trackeval):
    gt, res = case(builder)
    rep = evaluate(gt, res)
    compare_with_trackeval(gt, res, rep, classes=("car",))
    for k, v in expected().items():
        assert math.isclose(rep.combined["car"][k], v, rel_tol=1e-9), (k, rep.combined["car"][k], v)
