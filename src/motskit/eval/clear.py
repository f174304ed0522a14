"""CLEAR-MOT metrics on masks (MOTSA, sMOTSA, MOTSP, IDS, MT/PT/ML, Frag), as TrackEval's
`metrics/clear.py` computes them: per sequence, then summed over sequences.

IDS counts a matched GT mask whose tracker id differs from the one at that GT track's last
matched frame (gaps allowed). Frag is TrackEval's rule: per GT track, the number of
untracked -> tracked transitions minus one, where frames without any GT or any tracker mask
of the class are skipped (they do not break a track). Ratios divide by max(1, .).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

from motskit.eval.mots_metrics import ClassSeqData, EPS, MATCH_THRESHOLD, average_classes

INTEGER_FIELDS = ("CLR_TP", "CLR_FN", "CLR_FP", "IDSW", "MT", "PT", "ML", "Frag", "CLR_Frames")
FLOAT_FIELDS = ("MOTA", "MOTP", "MODA", "CLR_Re", "CLR_Pr", "MTR", "PTR", "MLR", "sMOTA", "MOTP_sum")
SUMMED_FIELDS = INTEGER_FIELDS + ("MOTP_sum",)


def eval_sequence(data: ClassSeqData) -> dict:
    res = {f: 0 for f in FLOAT_FIELDS + INTEGER_FIELDS}
    if data.num_tracker_dets == 0:
        res["CLR_FN"] = data.num_gt_dets
        res["ML"] = data.num_gt_ids
        res["MLR"] = 1.0
        return res
    if data.num_gt_dets == 0:
        res["CLR_FP"] = data.num_tracker_dets
        res["MLR"] = 1.0
        return res
    n_gt = data.num_gt_ids
    gt_id_count = np.zeros(n_gt)
    gt_matched_count = np.zeros(n_gt)
    gt_frag_count = np.zeros(n_gt)
    prev_tracker_id = np.full(n_gt, np.nan)
    prev_timestep_tracker_id = np.full(n_gt, np.nan)
    tp = fn = fp = idsw = 0
    motp_sum = 0.0
    for t in range(data.num_timesteps):
        g = data.gt_ids[t]
        k = data.tracker_ids[t]
        if len(g) == 0:
            fp += len(k)
            continue
        if len(k) == 0:
            fn += len(g)
            gt_id_count[g] += 1
            continue
        sim = data.similarity[t]
        u = data.unique_match[t]
        if u is not None:
            rows, cols = u
        else:  # ambiguous: TrackEval's scoring with the continuation bonus
            score = 1000 * (k[np.newaxis, :] == prev_timestep_tracker_id[g[:, np.newaxis]]) + sim
            score[sim < MATCH_THRESHOLD - EPS] = 0
            rows, cols = linear_sum_assignment(-score)
            ok = score[rows, cols] > 0 + EPS
            rows, cols = rows[ok], cols[ok]
        mg = g[rows]
        mk_ = k[cols]
        prev = prev_tracker_id[mg]
        idsw += int(np.sum(~np.isnan(prev) & (mk_ != prev)))
        gt_id_count[g] += 1
        gt_matched_count[mg] += 1
        not_prev = np.isnan(prev_timestep_tracker_id)
        prev_tracker_id[mg] = mk_
        prev_timestep_tracker_id[:] = np.nan
        prev_timestep_tracker_id[mg] = mk_
        gt_frag_count += not_prev & ~np.isnan(prev_timestep_tracker_id)
        n_m = len(mg)
        tp += n_m
        fn += len(g) - n_m
        fp += len(k) - n_m
        if n_m > 0:
            motp_sum += sum(sim[rows, cols])
    res.update(CLR_TP=tp, CLR_FN=fn, CLR_FP=fp, IDSW=idsw, MOTP_sum=motp_sum)
    ratio = gt_matched_count[gt_id_count > 0] / gt_id_count[gt_id_count > 0]
    res["MT"] = int(np.sum(ratio > 0.8))
    res["PT"] = int(np.sum(ratio >= 0.2)) - res["MT"]
    res["ML"] = n_gt - res["MT"] - res["PT"]
    res["Frag"] = int(np.sum(gt_frag_count[gt_frag_count > 0] - 1))
    res["CLR_Frames"] = data.num_timesteps
    return final_fields(res)


def final_fields(res: dict) -> dict:
    n_ids = res["MT"] + res["ML"] + res["PT"]
    m = max(1.0, res["CLR_TP"] + res["CLR_FN"])
    res["MTR"] = res["MT"] / max(1.0, n_ids)
    res["MLR"] = res["ML"] / max(1.0, n_ids)
    res["PTR"] = res["PT"] / max(1.0, n_ids)
    res["CLR_Re"] = res["CLR_TP"] / m
    res["CLR_Pr"] = res["CLR_TP"] / max(1.0, res["CLR_TP"] + res["CLR_FP"])
    res["MODA"] = (res["CLR_TP"] - res["CLR_FP"]) / m
    res["MOTA"] = (res["CLR_TP"] - res["CLR_FP"] - res["IDSW"]) / m
    res["MOTP"] = res["MOTP_sum"] / max(1.0, res["CLR_TP"])
    res["sMOTA"] = (res["MOTP_sum"] - res["CLR_FP"] - res["IDSW"]) / m
    return res


def combine_sequences(all_res: list[dict]) -> dict:
    """Sum counts (in the given order: sorted sequence names, like TrackEval) and recompute."""
    res = {f: sum(r[f] for r in all_res) for f in SUMMED_FIELDS}
    return final_fields(res)


def combine_classes(cls_res: list[dict]) -> dict:
    return average_classes(cls_res, INTEGER_FIELDS, FLOAT_FIELDS)
