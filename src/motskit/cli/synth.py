"""`motskit synth`: generate a synthetic KITTI-MOTS-like dataset (see motskit.data.synth)."""

from __future__ import annotations

from motskit.config import load
from motskit.data.synth import SCENARIOS, SynthConfig, generate


def _size(s: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in s.lower().split("x"))
    except ValueError:
        raise ValueError(f"--size {s!r}: expected WxH, e.g. 1242x375") from None
    return w, h


def register(sub) -> None:
    p = sub.add_parser(
        "synth",
        help="generate synthetic KITTI MOTS data (images, instance PNGs, txt, seqmaps)",
        description="Generate street sequences with cars and pedestrians in the KITTI MOTS "
                    "layout: training/image_02, instances, instances_txt, {train,val,fulltrain}.seqmap.",
    )
    p.add_argument("--out", required=True, help="output folder (must not exist or be empty unless --overwrite)")
    p.add_argument("--config", help="YAML with SynthConfig fields; the options below override it")
    p.add_argument("--sequences", type=int, help="number of sequences (default 4)")
    p.add_argument("--frames", type=int, help="frames per sequence (default 40)")
    p.add_argument("--size", help="WxH, default 1242x375")
    p.add_argument("--seed", type=int, help="generator seed (default 0): same seed, same data")
    p.add_argument("--density", type=float, help="traffic density factor (1.0 default)")
    p.add_argument("--scenario", choices=SCENARIOS,
                   help="default | crossing (look-alike pairs that pass or swap) | mixed (val = crossing)")
    p.add_argument("--backgrounds", help="folder of real frames to use as backgrounds")
    p.add_argument("--ego-prob", type=float, dest="ego_prob",
                   help="probability that a sequence is driven (moving camera); default 0")
    p.add_argument("--val-fraction", type=float, dest="val_fraction",
                   help="fraction of the sequences written to val.seqmap (held out)")
    p.add_argument("--workers", type=int, default=1, help="sequences rendered in parallel (output unchanged)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace an existing output folder, only if motskit synth wrote it (it holds the "
                        ".motskit-synth marker)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args) -> int:
    over = {}
    for k in ("sequences", "frames", "seed", "density", "scenario", "backgrounds", "val_fraction", "ego_prob"):
        v = getattr(args, k)
        if v is not None:
            over[k] = v
    if args.size:
        over["width"], over["height"] = _size(args.size)
    try:
        cfg = load(SynthConfig, args.config, over)
    except TypeError as e:
        raise ValueError(f"invalid synth config: {e}") from None
    names = generate(args.out, cfg, progress=not args.quiet, overwrite=args.overwrite,
                     workers=args.workers)
    val = set(cfg.val_sequences())
    print(f"wrote {len(names)} sequences x {cfg.frames} frames ({cfg.width}x{cfg.height}) to {args.out} "
          f"(train {len(names) - len(val)}, val {len(val)})")
    return 0
