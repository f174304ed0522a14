"""`motskit eval-seg`: COCO mask AP / AP50 / AP75 of a segmenter checkpoint (SOLOv2 or
Spatial Embeddings, read by motskit.models.load_segmenter) on a KITTI MOTS
layout split (e.g. the val.seqmap of `motskit synth` output). The last line printed is
`AP50: <value>` (0 to 1)."""

from __future__ import annotations

import json
import math
from pathlib import Path


def register(sub) -> None:
    p = sub.add_parser("eval-seg", help="COCO mask AP of a segmenter checkpoint on a KITTI MOTS split",
                       description="COCO mask AP, AP50 and AP75 (overall and per class) of a SOLOv2 or "
                                   "Spatial Embeddings checkpoint on one split of a KITTI MOTS layout root "
                                   "(e.g. `motskit synth` output). The last line printed is `AP50: <value>`.")
    p.add_argument("--weights", required=True, help="motskit segmenter checkpoint (.pt): SOLOv2 or Spatial Embeddings")
    p.add_argument("--data", required=True, help="dataset root in the KITTI MOTS layout")
    p.add_argument("--split", default="val",
                   help="seqmap name in the root (<split>.seqmap, evaluate_mots.seqmap.<split>) "
                        "or 'all' (default: val)")
    p.add_argument("--device", default="cpu", help="torch device: cpu, cuda, cuda:N or mps (checked first)")
    p.add_argument("--batch-size", type=int, default=4, help="frames per forward pass (default 4)")
    p.add_argument("--frame-stride", type=int, default=1, help="evaluate every n-th frame")
    p.add_argument("--test-size", default=None, metavar="LONGxSHORT",
                   help="SOLOv2 only: override the checkpoint's test_scale, e.g. 640x192")
    p.add_argument("--threads", type=int, default=None, help="torch CPU threads")
    p.add_argument("--json", default=None, help="also write the numbers to this JSON file")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args) -> int:
    import torch

    from motskit.app.checks import check_device, check_output_file
    from motskit.fileio import atomic_write_text
    from motskit.models import load_segmenter
    from motskit.models.segmenter import read_kind
    from motskit.models.solov2.evaluate import evaluate_segmenter

    args.device = check_device(args.device)
    if args.json:
        check_output_file(args.json, "--json")
    if args.threads:
        torch.set_num_threads(args.threads)
    overrides = None
    if args.test_size:
        try:
            a, b = (int(v) for v in args.test_size.lower().split("x"))
        except ValueError:
            raise ValueError(f"--test-size must be LONGxSHORT, got {args.test_size!r}") from None
        overrides = {"test_scale": [a, b]}
        if read_kind(args.weights) != "solov2":
            raise ValueError("--test-size applies to SOLOv2 checkpoints only")
    model = load_segmenter(args.weights, device=args.device, config_overrides=overrides)
    res = evaluate_segmenter(model, args.data, None if args.split == "all" else args.split, args.device,
                             args.batch_size, args.frame_stride, progress=not args.quiet)
    res["weights"] = str(args.weights)
    res["segmenter"] = model.kind
    res["data"] = str(args.data)
    res["split"] = args.split
    if args.json:
        p = Path(args.json)
        p.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(p, json.dumps(res, indent=2,
                                        default=lambda v: None if isinstance(v, float) and math.isnan(v) else str(v)))
    print(f"frames: {res['frames']}  gt instances: {res['gt_instances']}  detections: {res['detections']}")
    for name, v in res["AP50_per_class"].items():
        print(f"AP50[{name}]: {v:.4f}")
    print(f"AP: {res['AP']:.4f}")
    print(f"AP75: {res['AP75']:.4f}")
    print(f"AP50: {res['AP50']:.4f}")
    return 0
