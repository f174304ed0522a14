"""Run TrackEval 1.3.0 (the reference KITTI MOTS evaluation) through its file-based API.

Used as the oracle by tests/eval and by benchmarks/eval_speed.py. Loaded by path, not a
package module. Sequence lengths go in through SEQ_INFO (a one-line seqmap crashes
TrackEval's csv.Sniffer).
"""

from __future__ import annotations

import contextlib
import io
import tempfile
from pathlib import Path

import numpy as np

# motskit metric name -> (TrackEval metric, field, reduce)
NAME_MAP = {
    "sMOTSA": ("CLEAR", "sMOTA"), "MOTSA": ("CLEAR", "MOTA"), "MOTSP": ("CLEAR", "MOTP"),
    "MODSA": ("CLEAR", "MODA"), "Recall": ("CLEAR", "CLR_Re"), "Precision": ("CLEAR", "CLR_Pr"),
    "TP": ("CLEAR", "CLR_TP"), "FP": ("CLEAR", "CLR_FP"), "FN": ("CLEAR", "CLR_FN"),
    "IDS": ("CLEAR", "IDSW"), "MT": ("CLEAR", "MT"), "PT": ("CLEAR", "PT"), "ML": ("CLEAR", "ML"),
    "Frag": ("CLEAR", "Frag"), "MOTP_sum": ("CLEAR", "MOTP_sum"),
    "HOTA": ("HOTA", "HOTA"), "DetA": ("HOTA", "DetA"), "AssA": ("HOTA", "AssA"),
    "DetRe": ("HOTA", "DetRe"), "DetPr": ("HOTA", "DetPr"), "AssRe": ("HOTA", "AssRe"),
    "AssPr": ("HOTA", "AssPr"), "LocA": ("HOTA", "LocA"), "HOTA(0)": ("HOTA", "HOTA(0)"),
    "LocA(0)": ("HOTA", "LocA(0)"),
    "IDF1": ("Identity", "IDF1"), "IDR": ("Identity", "IDR"), "IDP": ("Identity", "IDP"),
    "IDTP": ("Identity", "IDTP"), "IDFN": ("Identity", "IDFN"), "IDFP": ("Identity", "IDFP"),
}


def run_trackeval(gt_dir, res_dir, seq_lengths: dict[str, int], classes=("car", "pedestrian"),
                  quiet: bool = True):
    """TrackEval on `<gt_dir>/<seq>.txt` vs `<res_dir>/<seq>.txt`.

    Returns the raw result dict `res[seq | 'COMBINED_SEQ'][cls][metric][field]`.
    """
    import trackeval

    gt_dir, res_dir = Path(gt_dir), Path(res_dir)
    with tempfile.TemporaryDirectory() as out:
        ds_cfg = {
            "GT_FOLDER": str(gt_dir), "GT_LOC_FORMAT": "{gt_folder}/{seq}.txt",
            "TRACKERS_FOLDER": str(res_dir.parent), "TRACKERS_TO_EVAL": [res_dir.name],
            "TRACKER_SUB_FOLDER": "", "OUTPUT_FOLDER": out, "CLASSES_TO_EVAL": list(classes),
            "SEQ_INFO": dict(seq_lengths), "PRINT_CONFIG": False,
        }
        ev_cfg = {
            "USE_PARALLEL": False, "PRINT_CONFIG": False, "PRINT_RESULTS": False, "TIME_PROGRESS": False,
            "PLOT_CURVES": False, "OUTPUT_SUMMARY": False, "OUTPUT_DETAILED": False, "LOG_ON_ERROR": None,
            "BREAK_ON_ERROR": True,
        }
        sink = io.StringIO()
        with contextlib.redirect_stdout(sink) if quiet else contextlib.nullcontext():
            evaluator = trackeval.Evaluator(ev_cfg)
            ds = trackeval.datasets.KittiMOTS(ds_cfg)
            metrics = [trackeval.metrics.HOTA(), trackeval.metrics.CLEAR({"THRESHOLD": 0.5, "PRINT_CONFIG": False}),
                       trackeval.metrics.Identity({"THRESHOLD": 0.5, "PRINT_CONFIG": False})]
            res, msg = evaluator.evaluate([ds], metrics)
    status = msg["KittiMOTS"][res_dir.name]
    if status != "Success":
        raise RuntimeError(f"TrackEval failed: {status}")
    return res["KittiMOTS"][res_dir.name]


def flatten(te_cls_res: dict) -> dict:
    """One TrackEval class result -> {motskit name: value} (HOTA arrays -> mean over alphas)."""
    out = {}
    for name, (metric, field) in NAME_MAP.items():
        v = te_cls_res[metric][field]
        if isinstance(v, np.ndarray) and v.ndim == 1 and v.shape[0] == 19:
            v = float(np.mean(v))
        out[name] = v
    return out


def class_mean(te_combined: dict, classes=("car", "pedestrian")) -> dict:
    """TrackEval's class-averaged combination (combine_classes_class_averaged), flattened."""
    import trackeval

    cls_res = {c: te_combined[c] for c in classes}
    comb = {}
    for m in (trackeval.metrics.HOTA(), trackeval.metrics.CLEAR({"PRINT_CONFIG": False}),
              trackeval.metrics.Identity({"PRINT_CONFIG": False})):
        comb[m.get_name()] = m.combine_classes_class_averaged({c: r[m.get_name()] for c, r in cls_res.items()})
    return flatten(comb)
