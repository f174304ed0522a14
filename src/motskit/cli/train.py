"""`motskit train {embed,seg}`: the training entry points of the two learned stages.

Each kind lives in its own module (motskit.cli._train_<kind>) with `register(subparsers)`.
"""

from __future__ import annotations

import importlib
import importlib.util

KINDS = ("embed", "seg")


def register(sub) -> None:
    p = sub.add_parser("train", help="train the embedder (embed) or the segmenter (seg)",
                       description="Train one of the two learned stages: `motskit train embed` (PointTrack "
                                   "embedder) or `motskit train seg` (SOLOv2 segmenter). Checkpoints, "
                                   "metrics.csv and run.json go to --out; --resume continues a run.")
    tsub = p.add_subparsers(dest="kind", metavar="KIND", required=True)
    for kind in KINDS:
        name = f"motskit.cli._train_{kind}"
        if importlib.util.find_spec(name) is not None:
            importlib.import_module(name).register(tsub)
