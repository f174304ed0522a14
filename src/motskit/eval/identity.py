"""Identity metrics (IDF1, IDR, IDP) as TrackEval's `metrics/identity.py` computes them:
one global assignment of GT ids to tracker ids per sequence, where a frame counts for a
pair when their mask IoU >= 0.5."""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

from motskit.eval.mots_metrics import ClassSeqData, MATCH_THRESHOLD, average_classes

INTEGER_FIELDS = ("IDTP", "IDFN", "IDFP")
FLOAT_FIELDS = ("IDF1", "IDR", "IDP")


def eval_sequence(data: ClassSeqData) -> dict:
    res = {f: 0 for f in FLOAT_FIELDS + INTEGER_FIELDS}
    if data.num_tracker_dets == 0:
        res["IDFN"] = data.num_gt_dets
        return res
    if data.num_gt_dets == 0:
        res["IDFP"] = data.num_tracker_dets
        return res
    n_g, n_k = data.num_gt_ids, data.num_tracker_ids
    pg, pk = [], []
    for t in range(data.num_timesteps):
        s = data.similarity[t]
        if s.size == 0:
            continue
        r, c = np.nonzero(s >= MATCH_THRESHOLD)
        if len(r):
            pg.append(data.gt_ids[t][r])
            pk.append(data.tracker_ids[t][c])
    pmc = np.zeros((n_g, n_k))
    if pg:
        np.add.at(pmc, (np.concatenate(pg), np.concatenate(pk)), 1)
    gt_id_count = np.bincount(np.concatenate(data.gt_ids), minlength=n_g).astype(float)
    tracker_id_count = np.bincount(np.concatenate(data.tracker_ids), minlength=n_k).astype(float)
    n = n_g + n_k
    fp_mat = np.zeros((n, n))
    fn_mat = np.zeros((n, n))
    fp_mat[n_g:, :n_k] = 1e10
    fn_mat[:n_g, n_k:] = 1e10
    fn_mat[:n_g, :n_k] = gt_id_count[:, None]
    fn_mat[np.arange(n_g), n_k + np.arange(n_g)] = gt_id_count
    fp_mat[:n_g, :n_k] = tracker_id_count[None, :]
    fp_mat[n_g + np.arange(n_k), np.arange(n_k)] = tracker_id_count
    fn_mat[:n_g, :n_k] -= pmc
    fp_mat[:n_g, :n_k] -= pmc
    rows, cols = linear_sum_assignment(fn_mat + fp_mat)
    res["IDFN"] = int(fn_mat[rows, cols].sum())
    res["IDFP"] = int(fp_mat[rows, cols].sum())
    res["IDTP"] = int(gt_id_count.sum()) - res["IDFN"]
    return final_fields(res)


def final_fields(res: dict) -> dict:
    res["IDR"] = res["IDTP"] / max(1.0, res["IDTP"] + res["IDFN"])
    res["IDP"] = res["IDTP"] / max(1.0, res["IDTP"] + res["IDFP"])
    res["IDF1"] = res["IDTP"] / max(1.0, res["IDTP"] + 0.5 * res["IDFP"] + 0.5 * res["IDFN"])
    return res


def combine_sequences(all_res: list[dict]) -> dict:
    res = {f: sum(r[f] for r in all_res) for f in INTEGER_FIELDS}
    return final_fields(res)


def combine_classes(cls_res: list[dict]) -> dict:
    return average_classes(cls_res, INTEGER_FIELDS, FLOAT_FIELDS)
