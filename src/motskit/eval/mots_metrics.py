"""Per-sequence, per-class preprocessing for KITTI MOTS evaluation (TrackEval's rules).

For every frame: mask IoU of all GT masks (classes 1, 2) against all tracker masks (one
pycocotools call on the RLEs, no decoding), and the IoA of each tracker mask with the
union of the frame's ignore regions (class 10). Per class, tracker masks that are not
matched (Hungarian on IoU >= 0.5 - eps) and lie more than half inside the ignore region
are removed before every metric. The result, `ClassSeqData`, holds the same per-frame ids
and similarity matrices as TrackEval's `get_preprocessed_seq_data`, so the metric modules
can reproduce its numbers bit for bit.

Speed: masks in one frame are disjoint, so an IoU >= 0.5 pair is unique in its row and
column almost always; then the matching is read off the matrix and the Hungarian solver is
skipped (it would return the same pairs). Ambiguous frames run the solver as TrackEval does.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pycocotools import mask as mask_utils
from scipy.optimize import linear_sum_assignment

from motskit.data import masks as mk
from motskit.data.classes import IGNORE
from motskit.data.containers import Detections, Sequence

EPS = float(np.finfo("float").eps)
MATCH_THRESHOLD = 0.5


def average_classes(cls_res: list[dict], summed, averaged, scalar: bool = True) -> dict:
    """TrackEval's class-averaged combination: count fields summed, the others averaged."""
    res = {f: sum(r[f] for r in cls_res) for f in summed}
    for f in averaged:
        m = np.mean([r[f] for r in cls_res], axis=0)
        res[f] = float(m) if scalar else m
    return res


@dataclass
class ClassSeqData:
    """One class of one sequence after preprocessing (TrackEval's `data` dict).

    gt_ids / tracker_ids: per frame, ids relabelled to 0..num_*_ids-1 (sorted by raw id).
    similarity: per frame, (len(gt_ids[t]), len(tracker_ids[t])) mask IoU.
    unique_match: per frame, (rows, cols) of the IoU >= 0.5 - eps pairs when each row and
    column has at most one (the CLEAR/preprocessing matching is then determined), else None.
    """

    seq: str
    cls: int
    num_timesteps: int
    gt_ids: list
    tracker_ids: list
    similarity: list
    unique_match: list
    num_gt_ids: int = 0
    num_tracker_ids: int = 0
    num_gt_dets: int = 0
    num_tracker_dets: int = 0
    raw_gt_ids: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    raw_tracker_ids: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))


_EMPTY_I = np.zeros(0, dtype=np.int64)


def _candidates(sim: np.ndarray):
    """(rows, cols) of IoU >= 0.5 - eps if unique per row and column, else None."""
    cand = sim >= MATCH_THRESHOLD - EPS
    if not cand.any():
        return _EMPTY_I, _EMPTY_I
    if (cand.sum(0) <= 1).all() and (cand.sum(1) <= 1).all():
        r, c = np.nonzero(cand)  # row-major: rows ascending, like linear_sum_assignment
        return r, c
    return None


def _preproc_matched_cols(sim: np.ndarray, unique) -> np.ndarray:
    """Tracker columns matched in TrackEval's preprocessing step."""
    if unique is not None:
        return unique[1]
    scores = sim.copy()
    scores[scores < MATCH_THRESHOLD - EPS] = -10000
    rows, cols = linear_sum_assignment(-scores)
    return cols[scores[rows, cols] > 0 + EPS]


def _frame_inputs(gt: Detections | None, res: Detections | None):
    """Per frame: GT classes/ids, tracker classes/ids, IoU (G x T) and tracker IoA with ignore."""
    if gt is None or len(gt) == 0:
        g_cls, g_ids, g_rles, ign = _EMPTY_I, _EMPTY_I, [], []
    else:
        is_ign = gt.classes == IGNORE
        rles = gt.get_rles()
        if is_ign.any():
            keep = np.flatnonzero(~is_ign)
            g_cls, g_ids = gt.classes[keep], gt.ids[keep]
            g_rles = [rles[i] for i in keep]
            ign = [rles[i] for i in np.flatnonzero(is_ign)]
        else:
            g_cls, g_ids, g_rles, ign = gt.classes, gt.ids, rles, []
    if res is None or len(res) == 0:
        t_cls, t_ids, t_rles = _EMPTY_I, _EMPTY_I, []
    else:
        t_cls, t_ids, t_rles = res.classes, res.ids, res.get_rles()
    n_g, n_t = len(g_rles), len(t_rles)
    if n_t == 0 or (n_g == 0 and not ign):
        return g_cls, g_ids, t_cls, t_ids, np.zeros((n_g, n_t)), np.zeros(n_t)
    # One pycocotools call: tracker masks against the GT masks (IoU, symmetric, the same
    # doubles as TrackEval's iou(gt, tracker)) and against the ignore union (IoA, crowd).
    gts = list(g_rles)
    crowd = [False] * n_g
    if ign:
        gts.append(mk.rle_merge(ign) if len(ign) > 1 else ign[0])
        crowd.append(True)
    o = np.asarray(mask_utils.iou(list(t_rles), gts, crowd), dtype=np.float64).reshape(n_t, len(gts))
    iou = np.ascontiguousarray(o[:, :n_g].T)
    ioa = o[:, n_g] if ign else np.zeros(n_t)
    return g_cls, g_ids, t_cls, t_ids, iou, ioa


def prepare_sequence(gt: Sequence, res: Sequence, class_ids) -> dict[int, ClassSeqData]:
    """Preprocess one sequence for each class in `class_ids` (KITTI MOTS class ids)."""
    n_t = gt.num_frames
    per = {c: dict(g=[], k=[], s=[], u=[]) for c in class_ids}
    for t in range(n_t):
        g_cls, g_ids, t_cls, t_ids, iou, ioa = _frame_inputs(gt.frames.get(t), res.frames.get(t))
        for c in class_ids:
            gi = np.flatnonzero(g_cls == c)
            ti = np.flatnonzero(t_cls == c)
            sim = iou[np.ix_(gi, ti)] if len(gi) and len(ti) else np.zeros((len(gi), len(ti)))
            tk = t_ids[ti]
            u = _candidates(sim) if len(gi) and len(ti) else (_EMPTY_I, _EMPTY_I)
            if len(ti):
                matched = _preproc_matched_cols(sim, u) if len(gi) else _EMPTY_I
                unmatched = np.ones(len(ti), bool)
                unmatched[matched] = False
                remove = unmatched & (ioa[ti] > 0.5 + EPS)
                if remove.any():
                    keep = ~remove
                    tk = tk[keep]
                    sim = sim[:, keep]
                    if u is not None:
                        # removed columns were unmatched: shift the kept matched columns
                        newcol = np.cumsum(keep) - 1
                        u = (u[0], newcol[u[1]])
            d = per[c]
            d["g"].append(g_ids[gi])
            d["k"].append(tk)
            d["s"].append(sim)
            d["u"].append(u)
    out = {}
    for c, d in per.items():
        out[c] = _relabel(gt.name, c, n_t, d["g"], d["k"], d["s"], d["u"])
    return out


def _relabel(seq, c, n_t, g_list, k_list, s_list, u_list) -> ClassSeqData:
    g_all = np.concatenate(g_list) if g_list else _EMPTY_I
    k_all = np.concatenate(k_list) if k_list else _EMPTY_I
    ug = np.unique(g_all)
    uk = np.unique(k_all)
    g_rel = [np.searchsorted(ug, g).astype(np.int64) if len(g) else _EMPTY_I for g in g_list]
    k_rel = [np.searchsorted(uk, k).astype(np.int64) if len(k) else _EMPTY_I for k in k_list]
    return ClassSeqData(
        seq=seq, cls=c, num_timesteps=n_t, gt_ids=g_rel, tracker_ids=k_rel, similarity=s_list,
        unique_match=u_list, num_gt_ids=len(ug), num_tracker_ids=len(uk),
        num_gt_dets=len(g_all), num_tracker_dets=len(k_all), raw_gt_ids=ug, raw_tracker_ids=uk,
    )
