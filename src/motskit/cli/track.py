"""`motskit track`: segment, embed and track a video, an image folder, a camera, a stream
or a KITTI MOTS root."""

from __future__ import annotations

from motskit.pipeline import PipelineConfig, format_timings

DESCRIPTION = """\
Segment (SOLOv2), embed (PointTrack) and track every frame of SOURCE, writing the results
frame by frame: <name>.txt (KITTI MOTS), <name>_trajectories.jsonl (per track: box, centre
of mass, score and predicted centres per frame), <name>_boxes.csv (MOT-style boxes),
<name>_overlay.mp4 (at the source's frame rate), timings.json and run.json. Files are
written as .partial and renamed when a sequence is complete. Everything is checked (output
folder, device, sources) before a model is loaded."""


def add_tracker_arg(p) -> None:
    """The one tracker option of every command that tracks."""
    p.add_argument("--tracker", default="default", metavar="PRESET|YAML",
                   help="tracker preset (default, paper, pointtrack) or a YAML file "
                        "(which may start with 'preset: NAME')")


def add_pipeline_args(p) -> None:
    p.add_argument("--segmenter", default="bundled", metavar="CKPT",
                   help="motskit segmenter checkpoint (SOLOv2 or Spatial Embeddings), a model-zoo name "
                        "(`motskit weights list`), or 'bundled' (default: the bundled synthetic-data weights)")
    p.add_argument("--embedder", default="bundled", metavar="CKPT",
                   help="PointTrack embedder checkpoint, a model-zoo name, 'bundled', or 'none' for "
                        "geometry-only tracking")
    add_tracker_arg(p)
    p.add_argument("--device", default="cpu", help="torch device: cpu, cuda, cuda:N or mps (checked first)")
    p.add_argument("--seed", type=int, default=0, help="seed of the embedder's point sampling (per sequence)")
    p.add_argument("--min-score", type=float, default=PipelineConfig.min_score,
                   help=f"segmentations below this score (0..1) are not tracked (default {PipelineConfig.min_score})")
    p.add_argument("--trust", action="store_true",
                   help="allow a full unpickle of the embedder checkpoint (runs any code it holds: "
                        "only for files you trust; without it checkpoints are read as tensors and plain data)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def pipeline_config(args) -> PipelineConfig:
    return PipelineConfig(
        segmenter=args.segmenter,
        embedder=None if str(args.embedder).lower() == "none" else args.embedder,
        tracker=args.tracker,
        device=args.device,
        seed=args.seed,
        min_score=args.min_score,
        trust=args.trust,
    )


def register(sub) -> None:
    p = sub.add_parser("track", help="track a video, image folder, camera, stream or KITTI MOTS root",
                       description=DESCRIPTION)
    p.add_argument("source", help="video file, folder of frames, single image, camera index (e.g. 0), "
                                  "stream URL (rtsp://, http://), or KITTI MOTS root (tracks every sequence)")
    p.add_argument("--out", required=True, help="output folder (created; must be writable)")
    p.add_argument("--sequences", nargs="*", metavar="SEQ", help="with a KITTI MOTS root: only these sequences")
    p.add_argument("--max-frames", type=int, default=None, metavar="N",
                   help="track at most N (>= 1) frames per sequence (default: all; needed to stop a camera)")
    p.add_argument("--outputs", nargs="+", default=None, metavar="KIND",
                   choices=("txt", "trajectories", "boxes", "video"),
                   help="what to write: txt trajectories boxes video (default: all; txt is always written)")
    p.add_argument("--no-video", action="store_true", help="do not write the overlay video")
    p.add_argument("--read-ahead", type=int, default=2, metavar="N",
                   help="frames decoded ahead on a thread, overlapping the model (0: none; default 2)")
    add_pipeline_args(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from motskit.app.track import OUTPUTS, run_tracking

    cfg = pipeline_config(args)
    outputs = tuple(args.outputs) if args.outputs else OUTPUTS
    if "txt" not in outputs:
        outputs = ("txt", *outputs)
    if args.no_video:
        outputs = tuple(o for o in outputs if o != "video")
    if args.read_ahead < 0:
        raise ValueError(f"--read-ahead {args.read_ahead}: must be >= 0")
    res = run_tracking(cfg, args.source, args.out, sequences=args.sequences, max_frames=args.max_frames,
                       progress=not args.quiet, outputs=outputs, read_ahead=args.read_ahead)
    print(f"tracked {sum(res['frames'].values())} frames -> {args.out}")
    print(format_timings(res["timings"]))
    return 0
