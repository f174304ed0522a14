"""KITTI MOTS evaluation in memory, equal to TrackEval 1.3.0's numbers.

    from motskit.eval import evaluate, load_for_eval
    gt, res = load_for_eval("data/instances_txt", "out/")
    report = evaluate(gt, res)            # EvalReport
    report.combined["car"]["sMOTSA"], report.mean["HOTA"], print(report.format_table())

Shaped like TrackEval: per sequence and class, preprocess (mots_metrics) and accumulate
(clear, hota, identity), then combine over sequences (sorted by name) and average the classes.
"""

from __future__ import annotations

import numpy as np

from motskit.data import masks as mk
from motskit.data.classes import CLASS_NAMES, IGNORE, class_id
from motskit.data.containers import Sequence
from motskit.eval import clear, hota, identity
from motskit.eval.loading import load_for_eval
from motskit.eval.mots_metrics import ClassSeqData, prepare_sequence
from motskit.eval.report import EvalReport, flatten

__all__ = ["evaluate", "load_for_eval", "EvalReport", "evaluate_sequence", "ClassSeqData"]

_METRICS = {"CLEAR": clear, "HOTA": hota, "Identity": identity}


def _check_pair(seq: str, gt: Sequence, res: Sequence, validate: bool) -> None:
    """Errors TrackEval would raise (or silently mis-handle) on in-memory input."""
    n = gt.num_frames
    bad = [t for t in res.frames if t >= n or t < 0]
    if bad:
        raise ValueError(f"sequence {seq}: result frame {min(bad) if min(bad) < 0 else max(bad)} "
                         f"outside the sequence length {n}")
    bad = [t for t in gt.frames if t >= n or t < 0]
    if bad:
        raise ValueError(f"sequence {seq}: GT frame {max(bad)} outside the sequence length {n}")
    for name, s in (("GT", gt), ("result", res)):
        for t, det in s.frames.items():
            if len(det) == 0:
                continue
            if gt.height and (det.height, det.width) != (gt.height, gt.width):
                raise ValueError(f"sequence {seq}, frame {t}: {name} size {det.height}x{det.width} "
                                 f"differs from the GT's {gt.height}x{gt.width}")
            if not validate:
                continue
            if (det.ids < 0).any():
                raise ValueError(f"sequence {seq}, frame {t}: {name} masks without track ids (-1)")
            ids = det.ids if name == "result" else det.ids[det.classes != IGNORE]
            if len(np.unique(ids)) != len(ids):
                raise ValueError(f"sequence {seq}, frame {t}: {name} has a track id more than once")
            pair = mk.overlapping_pair(det.get_rles())
            if pair is not None:
                raise ValueError(f"sequence {seq}, frame {t}: {name} masks {pair[0]} and {pair[1]} (ids "
                                 f"{det.ids[pair[0]]} and {det.ids[pair[1]]}) overlap; masks in one frame "
                                 "must be disjoint")


def evaluate_sequence(gt: Sequence, res: Sequence, class_ids) -> dict[int, dict]:
    """{class id: {'CLEAR': ..., 'HOTA': ..., 'Identity': ...}} for one sequence."""
    data = prepare_sequence(gt, res, class_ids)
    return {c: {m: mod.eval_sequence(d) for m, mod in _METRICS.items()} for c, d in data.items()}


def evaluate(gt: dict[str, Sequence], results: dict[str, Sequence], classes=("car", "pedestrian"),
             validate: bool = True, progress: bool = False) -> EvalReport:
    """KITTI MOTS metrics of `results` against `gt` (both {sequence name: Sequence}).

    Every GT sequence needs a result sequence (possibly with no frames); sequence lengths and
    image sizes come from the GT. validate=True checks ids and mask disjointness per frame
    (files read with read_txt are already checked; pass False to skip the repeat).
    """
    cids = [class_id(c) for c in classes]
    names = [CLASS_NAMES[c] for c in cids]
    if not gt:
        raise ValueError("no GT sequences to evaluate")
    missing = sorted(set(gt) - set(results))
    if missing:
        raise ValueError(f"no results for sequence(s) {', '.join(missing)}")
    seqs = sorted(gt)
    it = seqs
    if progress:
        from tqdm import tqdm

        it = tqdm(seqs, desc="eval", unit="seq")
    per_raw: dict[str, dict[str, dict]] = {}
    for seq in it:
        _check_pair(seq, gt[seq], results[seq], validate)
        r = evaluate_sequence(gt[seq], results[seq], cids)
        per_raw[seq] = {CLASS_NAMES[c]: v for c, v in r.items()}
    comb_raw = {
        c: {m: mod.combine_sequences([per_raw[s][c][m] for s in seqs]) for m, mod in _METRICS.items()}
        for c in names
    }
    mean_raw = {m: mod.combine_classes([comb_raw[c][m] for c in names]) for m, mod in _METRICS.items()}
    return EvalReport(
        classes=tuple(names),
        combined={c: flatten(comb_raw[c]) for c in names},
        mean=flatten(mean_raw),
        per_sequence={s: {c: flatten(per_raw[s][c]) for c in names} for s in seqs},
        raw={**comb_raw, "mean": mean_raw},
    )
