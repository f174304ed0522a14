"""`motskit associate`: track KITTI MOTS detection files (ids ignored, optional score column)."""

from __future__ import annotations

from motskit import config as cfgmod
from motskit.cli.track import add_tracker_arg
from motskit.runinfo import write_run_record

DESCRIPTION = """\
Track per-frame detections (a folder of KITTI MOTS txt files, one per sequence; the id
column is ignored, an optional 7th column is the score) into one valid, disjoint KITTI MOTS
txt per sequence in --out, in constant memory: each frame is written as it is tracked
(<seq>.txt.partial, renamed when the sequence is complete), and offline stitching of
tracks across short gaps works from per-track observations, then relabels the written
file. With --images and --embedder, appearance embeddings join the association."""


def register(sub) -> None:
    p = sub.add_parser("associate", help="track per-frame detections from KITTI MOTS txt files",
                       description=DESCRIPTION)
    p.add_argument("--detections", required=True, metavar="DIR", help="folder with one KITTI MOTS txt per sequence")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (one txt per input file; created)")
    add_tracker_arg(p)
    p.add_argument("--preset", default=None, help=argparse_suppress())
    p.add_argument("--config", default=None, help=argparse_suppress())
    p.add_argument("--images", default=None, metavar="DIR", help="images DIR/<seq>/<frame>.png (with --embedder)")
    p.add_argument("--embedder", default=None, metavar="CKPT",
                   help="PointTrack checkpoint or 'bundled' (with --images)")
    p.add_argument("--device", default="cpu", help="torch device for the embedder: cpu, cuda, cuda:N (checked first)")
    p.add_argument("--seed", type=int, default=0, help="seed of the embedder's point sampling (per sequence)")
    p.add_argument("--online", action="store_true",
                   help="no offline stitching: the ids the streaming tracker gives, frame by frame")
    p.add_argument("--trust", action="store_true",
                   help="allow a full unpickle of the embedder checkpoint (only for files you trust)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def argparse_suppress():
    import argparse

    return argparse.SUPPRESS


def run(args) -> int:
    from motskit.app.associate import associate_dir
    from motskit.app.checkpoints import load_embedder
    from motskit.app.checks import check_device, check_output_dir
    from motskit.tracking.config import load_tracker_config

    given = [o for o, v in (("--tracker", args.tracker if args.tracker != "default" else None),
                            ("--preset", args.preset), ("--config", args.config)) if v]
    if len(given) > 1:
        raise ValueError(f"give one of {' / '.join(given)} (--preset and --config are old names of --tracker)")
    tracker = args.config or args.preset or args.tracker
    cfg = load_tracker_config(tracker)
    if (args.images is None) != (args.embedder is None):
        raise ValueError("--images and --embedder go together")
    from pathlib import Path

    if args.images is not None and not Path(args.images).is_dir():
        raise FileNotFoundError(f"--images {args.images}: image folder not found")
    if not Path(args.detections).is_dir():
        raise FileNotFoundError(f"--detections {args.detections}: detections folder not found")
    check_output_dir(args.out)
    embedder = None
    if args.embedder:
        check_device(args.device)
        embedder = load_embedder(args.embedder, args.device, trust=args.trust)
    stats = associate_dir(args.detections, args.out, cfg, images=args.images, embedder=embedder,
                          progress=not args.quiet, seed=args.seed, offline=not args.online)
    write_run_record(args.out, config=cfgmod.to_dict(cfg), seed=args.seed if embedder is not None else None,
                     extra={"tracker": tracker, "embedder": args.embedder,
                            "offline_stitching": not args.online,
                            "sequences": stats}, name="associate_run.json")
    n = sum(s["tracked_masks"] for s in stats.values())
    print(f"associated {len(stats)} sequences, {n} tracked masks -> {args.out}")
    return 0
