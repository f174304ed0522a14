"""`motskit convert --from {mmdet,solo,adelaidet} IN.pth --out OUT`: published SOLOv2
checkpoint -> motskit checkpoint (strict key mapping; see motskit.models.solov2.convert)."""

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


def run(args) -> int:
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
    p = sub.add_parser("convert", help="convert a published SOLOv2 checkpoint to motskit's layout")
    p.add_argument("--from", dest="source", required=True, choices=FORMATS,
                   help="layout of the input: mmdet (mmdetection 2.x/3.x), solo (WXinlong/SOLO), "
                        "adelaidet (AdelaiDet/detectron2)")
    p.add_argument("input", help="published checkpoint (.pth; .pkl with --trust)")
    p.add_argument("--out", required=True, help="motskit checkpoint to write")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a SOLOv2Config field, e.g. --set test_scale=[1333,800]")
    p.add_argument("--trust", action="store_true",
                   help="allow a full unpickle (needed for mmdet 3.x files with training state)")
    p.set_defaults(func=run)
