"""`motskit track`: segment, embed and track a video, an image folder or a KITTI MOTS root."""

from __future__ import annotations

from motskit.pipeline import PipelineConfig, format_timings, run_tracking


def add_pipeline_args(p) -> None:
    p.add_argument("--segmenter", default="bundled", help="SOLOv2 checkpoint (default: bundled weights)")
    p.add_argument("--embedder", default="bundled",
                   help="PointTrack checkpoint, 'bundled', or 'none' for geometry-only tracking")
    p.add_argument("--tracker", default="default", help="tracker preset (default, paper, pointtrack) or YAML")
    p.add_argument("--device", default="cpu", help="torch device, e.g. cpu or cuda:0")
    p.add_argument("--seed", type=int, default=0, help="seed of the point sampling")
    p.add_argument("--min-score", type=float, default=PipelineConfig.min_score,
                   help=f"segmentations below this score are not tracked (default {PipelineConfig.min_score})")


def pipeline_config(args) -> PipelineConfig:
    return PipelineConfig(
        segmenter=args.segmenter,
        embedder=None if str(args.embedder).lower() == "none" else args.embedder,
        tracker=args.tracker,
        device=args.device,
        seed=args.seed,
        min_score=args.min_score,
    )


def register(sub) -> None:
    p = sub.add_parser("track", help="track a video, image folder or KITTI MOTS root into KITTI MOTS txt")
    p.add_argument("source", help="video file, folder of frames, or KITTI MOTS root (tracks every sequence)")
    p.add_argument("--out", required=True, help="output folder (one <name>.txt per sequence)")
    p.add_argument("--sequences", nargs="*", help="with a KITTI MOTS root: only these sequences")
    p.add_argument("--max-frames", type=int, default=None)
    p.add_argument("--no-video", action="store_true", help="do not write the overlay video")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_pipeline_args(p)
    p.set_defaults(func=run)


def run(args) -> int:
    cfg = pipeline_config(args)
    res = run_tracking(cfg, args.source, args.out, sequences=args.sequences, max_frames=args.max_frames,
                       video=not args.no_video, progress=not args.quiet)
    print(f"tracked {sum(res['frames'].values())} frames -> {args.out}")
    print(format_timings(res["timings"]))
    return 0
