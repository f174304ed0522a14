"""`motskit demo`: the whole method on a built-in default, end to end, with no download.

Generates a held-out synthetic KITTI MOTS sequence (a seed no bundled model was trained
on), tracks it with the bundled SOLOv2 and PointTrack weights, scores it against its
ground truth with the KITTI MOTS metrics, and prints the per-stage latency.
"""

from __future__ import annotations

import json
from pathlib import Path

from motskit.cli.track import add_pipeline_args, pipeline_config
from motskit.data.synth import SCENARIOS, SynthConfig, generate
from motskit.eval import evaluate, load_for_eval
from motskit.fileio import atomic_write_text
from motskit.pipeline import format_timings

DEMO_SEED = 20261212  # not a training seed of any bundled model


def register(sub) -> None:
    p = sub.add_parser("demo", help="track a built-in synthetic sequence with the bundled weights and score it",
                       description=__doc__.split("\n\n", 1)[1].strip())
    p.add_argument("--out", default="demo_out", help="output folder (data/, results/, eval.json)")
    p.add_argument("--frames", type=int, default=40, help="length of the generated sequence (>= 2)")
    p.add_argument("--size", default="1242x375", help="WxH of the generated sequence")
    p.add_argument("--scenario", default="crossing", choices=SCENARIOS, help="synthetic scenario")
    p.add_argument("--data-seed", type=int, default=DEMO_SEED,
                   help=f"seed of the generated sequence (default {DEMO_SEED}: no bundled model was trained on it)")
    add_pipeline_args(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from motskit.app.checks import check_device, check_output_dir
    from motskit.app.track import run_tracking
    from motskit.cli.synth import _size

    out = check_output_dir(args.out)
    w, h = _size(args.size)
    if args.frames < 2:
        raise ValueError(f"--frames {args.frames}: must be >= 2")
    check_device(args.device)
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
    atomic_write_text(out / "eval.json", json.dumps(report.to_json(), indent=2))
    print(report.format_table())
    print()
    print("per-frame latency (this machine)")
    print(format_timings(res["timings"]))
    print(f"\nresults: {results}/*.txt, overlay video: {results}/*_overlay.mp4, metrics: {out / 'eval.json'}")
    return 0
