"""`motskit convert --from {mmdet,solo,adelaidet,pointtrack} IN --out OUT`: a published
checkpoint -> motskit checkpoint (strict key mapping). SOLOv2 layouts: see
motskit.models.solov2.convert; pointtrack (PointTrack's `best_seed_model.pthCar` Spatial
Embeddings segmenter or `PointTrack.pthCar` embedder, told apart by their keys): see
motskit.models.pointtrack.convert."""

from __future__ import annotations

import yaml

from motskit.models.solov2.convert import FORMATS


def _parse_set(items: list[str]) -> dict:
    out = {}
    for it in items or []:
        if "=" not in it:
            raise ValueError(f"--set expects KEY=VALUE, got {it!r}")
        k, v = it.split("=", 1)
        out[k.strip()] = yaml.safe_load(v)
    return out


def _run_pointtrack(args) -> int:
    from motskit.config import from_dict, to_dict
    from motskit.models.pointtrack.convert import convert_pointtrack_file
    from motskit.models.spatial_embeddings.config import SEConfig

    overrides = _parse_set(args.set)
    if overrides:
        base = to_dict(SEConfig())
        base.update(overrides)
        overrides = {k: getattr(from_dict(SEConfig, base, "--set"), k) for k in overrides}
    info = convert_pointtrack_file(args.input, args.out, overrides)
    c = info["config"]
    if info["kind"] == "spatial_embeddings":
        print(f"converted {args.input} (PointTrack Spatial Embeddings segmenter) -> {args.out}: classes "
              f"{list(c.classes)}, n_sigma {c.n_sigma}, input padded to {c.pad_to}, threshold {c.threshold}, "
              f"min_pixel {c.min_pixel}, {info['parameters'] / 1e6:.2f}M parameters; use it as --segmenter")
    else:
        print(f"converted {args.input} (PointTrack embedder) -> {args.out}: classes {list(c.classes)}, "
              f"{c.net.emb_dim}-d embeddings, PointTrack-exact point clouds ({c.points.n_fg} + {c.points.n_env} "
              f"points), {info['parameters'] / 1e6:.2f}M parameters; use it as --embedder")
    return 0


def run(args) -> int:
    if args.source == "pointtrack":
        return _run_pointtrack(args)
    from motskit.config import from_dict, to_dict
    from motskit.models.solov2.config import SOLOv2Config
    from motskit.models.solov2.convert import convert_file

    overrides = _parse_set(args.set)
    if overrides:  # validate names/types the same way config files are
        base = to_dict(SOLOv2Config())
        base.update(overrides)
        overrides = {k: getattr(from_dict(SOLOv2Config, base, "--set"), k) for k in overrides}
    model = convert_file(args.input, args.source, args.out, overrides, trust=args.trust)
    c = model.config
    n = sum(p.numel() for p in model.parameters())
    print(f"converted {args.input} ({args.source}) -> {args.out}: {c.backbone}, FPN {c.fpn_channels}, "
          f"towers {c.tower_convs}x{c.tower_width}, E={c.kernel_channels}, {c.num_classes} classes"
          f"{' (COCO label map -> car/pedestrian)' if c.label_map else ''}, {n / 1e6:.1f}M parameters")
    return 0


def register(sub) -> None:
    p = sub.add_parser("convert", help="convert a published SOLOv2 / PointTrack checkpoint to motskit's layout",
                       description="Convert a published checkpoint (mmdetection, WXinlong/SOLO or AdelaiDet "
                                   "SOLOv2; PointTrack's Spatial Embeddings segmenter or embedder) into a "
                                   "motskit checkpoint, strictly: a missing, extra or mis-shaped tensor is an "
                                   "error naming it. Read as tensors only unless --trust.")
    p.add_argument("--from", dest="source", required=True, choices=(*FORMATS, "pointtrack"),
                   help="layout of the input: mmdet (mmdetection 2.x/3.x), solo (WXinlong/SOLO), "
                        "adelaidet (AdelaiDet/detectron2), pointtrack (PointTrack's best_seed_model.pthCar "
                        "or PointTrack.pthCar; the kind is read from the keys)")
    p.add_argument("input", help="published checkpoint (.pth; .pkl with --trust)")
    p.add_argument("--out", required=True, help="motskit checkpoint to write")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a config field (SOLOv2Config, or SEConfig for a pointtrack SE file), "
                        "e.g. --set test_scale=[1333,800]")
    p.add_argument("--trust", action="store_true",
                   help="allow a full unpickle (needed for mmdet 3.x files with training state)")
    p.set_defaults(func=run)
