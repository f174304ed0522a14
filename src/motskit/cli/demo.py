"""`motskit demo`: the whole method on a built-in default, end to end, with no download.

Generates a held-out synthetic KITTI MOTS sequence (a seed no bundled model was trained
on), tracks it with the bundled SOLOv2 and PointTrack weights, scores it against its
ground truth with the KITTI MOTS metrics, and prints the per-stage latency.
"""

from __future__ import annotations

import json
from pathlib import Path

from motskit.cli.track import add_pipeline_args, pipeline_config
from motskit.data.synth import SynthConfig, generate
from motskit.eval import evaluate, load_for_eval
from motskit.pipeline import format_timings, run_tracking

DEMO_SEED = 20261212  # not a training seed of any bundled model


def register(sub) -> None:
    p = sub.add_parser("demo", help="track a built-in synthetic sequence with the bundled weights and score it")
    p.add_argument("--out", default="demo_out", help="output folder (data/, results/, eval.json)")
    p.add_argument("--frames", type=int, default=40)
    p.add_argument("--size", default="1242x375", help="WxH of the generated sequence")
    p.add_argument("--scenario", default="crossing", help="synthetic scenario (default, crossing)")
    p.add_argument("--data-seed", type=int, default=DEMO_SEED)
    p.add_argument("--quiet", action="store_true")
    add_pipeline_args(p)
    p.set_defaults(func=run)


def run(args) -> int:
    out = Path(args.out)
    w, h = (int(v) for v in args.size.lower().split("x"))
    data = out / "data"
    scfg = SynthConfig(width=w, height=h, frames=args.frames, sequences=1, seed=args.data_seed,
                       scenario=args.scenario, val_fraction=1.0)
    print(f"[1/3] generating a {args.frames}-frame {w}x{h} synthetic sequence -> {data}")
    generate(data, scfg, progress=not args.quiet, overwrite=True)
    results = out / "results"
    cfg = pipeline_config(args)
    print(f"[2/3] tracking with segmenter={cfg.segmenter} embedder={cfg.embedder} tracker={cfg.tracker} "
          f"on {cfg.device}")
    res = run_tracking(cfg, data, results, video=True, progress=not args.quiet)
    print("[3/3] KITTI MOTS evaluation against the generated ground truth")
    gt, tr = load_for_eval(data, results)
    report = evaluate(gt, tr)
    (out / "eval.json").write_text(json.dumps(report.to_json(), indent=2))
    print(report.format_table())
    print()
    print("per-frame latency (this machine)")
    print(format_timings(res["timings"]))
    print(f"\nresults: {results}/*.txt, overlay video: {results}/*_overlay.mp4, metrics: {out / 'eval.json'}")
    return 0
