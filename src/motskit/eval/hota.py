"""HOTA on masks (HOTA, DetA, AssA, LocA, DetRe/DetPr, AssRe/AssPr), as TrackEval's
`metrics/hota.py` computes them.

S = mask IoU with no gate. A global alignment score per (GT id, tracker id) weights a
per-frame Hungarian assignment; each of the 19 thresholds alpha = 0.05..0.95 then keeps
the pairs with S >= alpha. Fields are 19-element arrays; reports use their mean. The
per-alpha work is vectorised; sums are formed in TrackEval's order so values match exactly.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

from motskit.eval.mots_metrics import ClassSeqData, EPS, average_classes

ALPHAS = np.arange(0.05, 0.99, 0.05)
N_ALPHA = len(ALPHAS)
INTEGER_ARRAY_FIELDS = ("HOTA_TP", "HOTA_FN", "HOTA_FP")
FLOAT_ARRAY_FIELDS = ("HOTA", "DetA", "AssA", "DetRe", "DetPr", "AssRe", "AssPr", "LocA", "OWTA")
FLOAT_FIELDS = ("HOTA(0)", "LocA(0)", "HOTALocA(0)")


def _empty(data: ClassSeqData) -> dict:
    res = {f: np.zeros(N_ALPHA) for f in FLOAT_ARRAY_FIELDS + INTEGER_ARRAY_FIELDS}
    for f in FLOAT_FIELDS:
        res[f] = 0
    res["LocA"] = np.ones(N_ALPHA)
    res["LocA(0)"] = 1.0
    if data.num_tracker_dets == 0:
        res["HOTA_FN"] = data.num_gt_dets * np.ones(N_ALPHA)
    else:
        res["HOTA_FP"] = data.num_tracker_dets * np.ones(N_ALPHA)
    return res


def eval_sequence(data: ClassSeqData) -> dict:
    if data.num_tracker_dets == 0 or data.num_gt_dets == 0:
        return _empty(data)
    n_g, n_k = data.num_gt_ids, data.num_tracker_ids
    pmc = np.zeros((n_g, n_k))
    gt_id_count = np.zeros((n_g, 1))
    tracker_id_count = np.zeros((1, n_k))
    frames = []
    for t in range(data.num_timesteps):
        g = data.gt_ids[t]
        k = data.tracker_ids[t]
        if len(g):
            gt_id_count[g, 0] += 1
        if len(k):
            tracker_id_count[0, k] += 1
        if len(g) == 0 or len(k) == 0:
            continue
        sim = data.similarity[t]
        if not sim.any():  # no overlap at all: adds nothing, matches nothing (exactly)
            continue
        denom = sim.sum(0)[np.newaxis, :] + sim.sum(1)[:, np.newaxis] - sim
        sim_iou = np.zeros_like(sim)
        m = denom > 0 + EPS
        sim_iou[m] = sim[m] / denom[m]
        pmc[g[:, np.newaxis], k[np.newaxis, :]] += sim_iou
        frames.append(t)
    gas = pmc / (gt_id_count + tracker_id_count - pmc)

    tp = np.zeros(N_ALPHA)
    loca = np.zeros(N_ALPHA)
    thr = (ALPHAS - EPS)[:, np.newaxis]
    pg, pk, pmask = [], [], []
    for t in frames:
        g = data.gt_ids[t]
        k = data.tracker_ids[t]
        sim = data.similarity[t]
        score = gas[g[:, np.newaxis], k[np.newaxis, :]] * sim
        rows, cols = linear_sum_assignment(-score)
        s = sim[rows, cols]
        keep = s >= thr  # (19, n_pairs)
        tp += keep.sum(1)
        # LocA: per alpha, the frame's sum in row order (a cumsum adds sequentially), then accumulate
        loca += np.cumsum(np.where(keep, s, 0.0), axis=1)[:, -1]
        any_a = keep.any(0)
        if any_a.any():
            pg.append(g[rows[any_a]])
            pk.append(k[cols[any_a]])
            pmask.append(keep[:, any_a])
    res = {}
    res["HOTA_TP"] = tp
    res["HOTA_FN"] = data.num_gt_dets - tp
    res["HOTA_FP"] = data.num_tracker_dets - tp
    for f in ("AssA", "AssRe", "AssPr"):
        res[f] = np.zeros(N_ALPHA)
    if pg:
        pg = np.concatenate(pg)
        pk = np.concatenate(pk)
        pmask = np.concatenate(pmask, axis=1)
        for a in range(N_ALPHA):
            mc = np.zeros((n_g, n_k))
            sel = pmask[a]
            np.add.at(mc, (pg[sel], pk[sel]), 1)
            denom_tp = np.maximum(1, tp[a])
            ass_a = mc / np.maximum(1, gt_id_count + tracker_id_count - mc)
            res["AssA"][a] = np.sum(mc * ass_a) / denom_tp
            ass_re = mc / np.maximum(1, gt_id_count)
            res["AssRe"][a] = np.sum(mc * ass_re) / denom_tp
            ass_pr = mc / np.maximum(1, tracker_id_count)
            res["AssPr"][a] = np.sum(mc * ass_pr) / denom_tp
    res["LocA"] = np.maximum(1e-10, loca) / np.maximum(1e-10, tp)
    return final_fields(res)


def final_fields(res: dict) -> dict:
    tp, fn, fp = res["HOTA_TP"], res["HOTA_FN"], res["HOTA_FP"]
    res["DetRe"] = tp / np.maximum(1, tp + fn)
    res["DetPr"] = tp / np.maximum(1, tp + fp)
    res["DetA"] = tp / np.maximum(1, tp + fn + fp)
    res["HOTA"] = np.sqrt(res["DetA"] * res["AssA"])
    res["OWTA"] = np.sqrt(res["DetRe"] * res["AssA"])
    res["HOTA(0)"] = res["HOTA"][0]
    res["LocA(0)"] = res["LocA"][0]
    res["HOTALocA(0)"] = res["HOTA(0)"] * res["LocA(0)"]
    return res


def combine_sequences(all_res: list[dict]) -> dict:
    res = {f: sum(r[f] for r in all_res) for f in INTEGER_ARRAY_FIELDS}
    w = np.maximum(1.0, res["HOTA_TP"])
    for f in ("AssRe", "AssPr", "AssA"):
        res[f] = sum(r[f] * r["HOTA_TP"] for r in all_res) / w
    loca_w = sum(r["LocA"] * r["HOTA_TP"] for r in all_res)
    res["LocA"] = np.maximum(1e-10, loca_w) / np.maximum(1e-10, res["HOTA_TP"])
    return final_fields(res)


def combine_classes(cls_res: list[dict]) -> dict:
    return average_classes(cls_res, INTEGER_ARRAY_FIELDS, FLOAT_FIELDS + FLOAT_ARRAY_FIELDS, scalar=False)
