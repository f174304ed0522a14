"""`motskit associate`: track KITTI MOTS detection files (ids ignored, optional score column)."""

from __future__ import annotations

from motskit import config as cfgmod
from motskit.runinfo import write_run_record


def register(sub) -> None:
    p = sub.add_parser("associate", help="track per-frame detections from KITTI MOTS txt files")
    p.add_argument("--detections", required=True, help="folder with one KITTI MOTS txt per sequence")
    p.add_argument("--out", required=True, help="output folder (one txt per input file)")
    p.add_argument("--preset", default=None, help="tracker preset: default, paper or pointtrack")
    p.add_argument("--config", default=None,
                   help="tracker YAML (may start with 'preset: NAME'); overrides --preset")
    p.add_argument("--images", default=None, help="images DIR/<seq>/<frame>.png (with --embedder)")
    p.add_argument("--embedder", default=None, help="PointTrack embedder checkpoint (with --images)")
    p.add_argument("--device", default="cpu", help="torch device for the embedder")
    p.add_argument("--seed", type=int, default=0, help="seed of the embedder's point sampling (per sequence)")
    p.add_argument("--online", action="store_true",
                   help="no offline stitching: the ids the streaming tracker gives, frame by frame")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args) -> int:
    from motskit.tracking.associate_files import associate_dir, load_embedder
    from motskit.tracking.config import load_tracker_config

    if args.config and args.preset:
        raise ValueError("give --preset or --config, not both (a YAML can say 'preset: NAME')")
    cfg = load_tracker_config(args.config or args.preset or "default")
    if (args.images is None) != (args.embedder is None):
        raise ValueError("--images and --embedder go together")
    embedder = load_embedder(args.embedder, args.device) if args.embedder else None
    stats = associate_dir(args.detections, args.out, cfg, images=args.images, embedder=embedder,
                          progress=not args.quiet, seed=args.seed, offline=not args.online)
    write_run_record(args.out, config=cfgmod.to_dict(cfg), seed=args.seed if embedder is not None else None,
                     extra={"preset": args.preset, "config_file": args.config, "embedder": args.embedder,
                            "offline_stitching": not args.online,
                            "sequences": stats}, name="associate_run.json")
    n = sum(s["tracked_masks"] for s in stats.values())
    print(f"associated {len(stats)} sequences, {n} tracked masks -> {args.out}")
    return 0
