"""The PointTrack embedder's validation by tracking: the GT masks of the val sequences (ids
stripped) are tracked with motskit's tracker, with the embedder's embeddings, and scored.
Passed to motskit.models.pointtrack.train.train as `validate` (models/ does not import the
tracker)."""

from __future__ import annotations

import time

import numpy as np

from motskit.data.kitti_mots import KittiMOTSLayout
from motskit.models.pointtrack.embedder import Embedder
from motskit.models.pointtrack.train import OutOfTime, distance_stats


def track_and_evaluate(layout: KittiMOTSLayout, sequences, embedder: Embedder | None, tracker: str = "default",
                       max_frames: int = 0, class_names=("car", "pedestrian"), deadline: float | None = None,
                       cache: dict | None = None) -> dict:
    """Track the GT masks of `sequences` (ids stripped) with the tracker, with embeddings
    from `embedder` (None: geometry only), and evaluate -> {'IDS', 'AssA', per class; with
    an embedder also 'distances' (`distance_stats` of the GT ids)}.

    deadline: a time.perf_counter() value; past it, raises OutOfTime between frames.
    cache: a dict kept by the caller across calls (GT and images are read once)."""
    from motskit.data.containers import Detections, Sequence
    from motskit.eval import evaluate
    from motskit.tracking import load_tracker_config
    from motskit.app.associate import track_sequence

    tcfg = load_tracker_config(tracker)
    cache = {} if cache is None else cache
    gts, results, records = {}, {}, []
    for s in sequences:
        if ("gt", s, max_frames) not in cache:
            gt = layout.load_gt(s)
            n = gt.num_frames if not max_frames else min(gt.num_frames, max_frames)
            cache[("gt", s, max_frames)] = Sequence(gt.name, gt.height, gt.width,
                                                    {t: d for t, d in gt.frames.items() if t < n}, n)
        gt = cache[("gt", s, max_frames)]
        n = gt.num_frames
        inp = Sequence(gt.name, gt.height, gt.width,
                       {t: Detections(d.height, d.width, d.classes, d.scores, np.full(len(d), -1), rles=d.get_rles())
                        for t, d in gt.frames.items()}, n)
        embed = None
        if embedder is not None:
            embedder.reset(0)
            known = set(embedder.model.class_ids)

            def embed(t, det, s=s, gt=gt):
                if deadline is not None and time.perf_counter() > deadline:
                    raise OutOfTime(f"validation stopped at the deadline ({s} frame {t})")
                key = ("img", s, t)
                img = cache[key] if key in cache else layout.read_image(s, t)
                if cache.get("keep_images", True):
                    cache[key] = img
                e = embedder.embed(img, det)
                g = gt.frames[t]
                records.extend((s, t, int(i), int(c), v) for i, c, v in zip(g.ids, g.classes, e) if c in known)
                return e

        frames = track_sequence(inp, tcfg, embed)
        results[s] = Sequence(gt.name, gt.height, gt.width, frames, n)
        gts[s] = gt
    rep = evaluate(gts, results, classes=class_names, validate=False)
    out = {"IDS": int(sum(rep.combined[c]["IDS"] for c in rep.classes)), "AssA": float(rep.mean["AssA"])}
    for c in rep.classes:
        out[c] = {k: rep.combined[c][k] for k in ("IDS", "AssA", "HOTA", "sMOTSA")}
    if embedder is not None:
        out["distances"] = distance_stats(records)
    return out
