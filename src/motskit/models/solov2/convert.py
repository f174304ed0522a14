"""Convert published SOLOv2 checkpoints (mmdetection 2.x/3.x, WXinlong/SOLO, AdelaiDet) to
motskit's module layout (spec section 5), strictly.

Every source tensor must map to exactly one motskit tensor, every motskit parameter and
buffer must be filled (BatchNorm's `num_batches_tracked` counter is the one optional
entry), shapes must agree; anything else is a ValueError listing the offending keys. The
network size (depth, widths, tower depth, E, number of classes) is read from the tensors;
an 80-class COCO head gets the COCO -> car/pedestrian label map. Deformable convolutions
(DCN) are not supported and are reported as such.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Callable
from pathlib import Path

import torch

from motskit.models.solov2.config import (COCO_LABEL_MAP, LIGHT_SCALE_RANGES, STANDARD_SCALE_RANGES,
                                          SOLOv2Config)
from motskit.models.solov2.model import SOLOv2

FORMATS = ("mmdet", "solo", "adelaidet")
_OPTIONAL = ("num_batches_tracked",)

Rule = tuple[str, "str | Callable[[re.Match], str]"]

_BACKBONE_TV = [(r"backbone\.((?:conv1|bn1|layer[1-4])\..+)", r"backbone.\1")]
_NECK_MMDET = [(r"neck\.(lateral_convs|fpn_convs)\.(\d+)\.conv\.(weight|bias)", r"neck.\1.\2.\3")]
_GN = r"(conv\.weight|gn\.weight|gn\.bias)"

RULES: dict[str, list[Rule]] = {
    "mmdet": _BACKBONE_TV + _NECK_MMDET + [
        (rf"mask_head\.kernel_convs\.(\d+)\.{_GN}", r"head.kernel_convs.\1.\2"),
        (rf"mask_head\.cls_convs\.(\d+)\.{_GN}", r"head.cate_convs.\1.\2"),
        (r"mask_head\.conv_kernel\.(weight|bias)", r"head.kernel_pred.\1"),
        (r"mask_head\.conv_cls\.(weight|bias)", r"head.cate_pred.\1"),
        (rf"mask_head\.mask_feature_head\.convs_all_levels\.(\d)\.conv(\d)\.{_GN}",
         r"mask_feat.convs_all_levels.\1.conv\2.\3"),
        (rf"mask_head\.mask_feature_head\.conv_pred\.{_GN}", r"mask_feat.conv_pred.\1"),
    ],
    "solo": _BACKBONE_TV + _NECK_MMDET + [
        (rf"bbox_head\.kernel_convs\.(\d+)\.{_GN}", r"head.kernel_convs.\1.\2"),
        (rf"bbox_head\.cate_convs\.(\d+)\.{_GN}", r"head.cate_convs.\1.\2"),
        (r"bbox_head\.solo_kernel\.(weight|bias)", r"head.kernel_pred.\1"),
        (r"bbox_head\.solo_cate\.(weight|bias)", r"head.cate_pred.\1"),
        (rf"mask_feat_head\.convs_all_levels\.(\d)\.conv(\d)\.{_GN}",
         r"mask_feat.convs_all_levels.\1.conv\2.\3"),
        (rf"mask_feat_head\.conv_pred\.0\.{_GN}", r"mask_feat.conv_pred.\1"),
    ],
}


def _d2_stage(m: re.Match) -> str:
    layer = int(m.group(1)) - 1
    rest = m.group(3)
    rest = re.sub(r"^conv(\d)\.norm\.", r"bn\1.", rest)
    rest = re.sub(r"^shortcut\.norm\.", "downsample.1.", rest)
    rest = re.sub(r"^shortcut\.weight$", "downsample.0.weight", rest)
    return f"backbone.layer{layer}.{m.group(2)}.{rest}"


def _d2_tower(m: re.Match) -> str:
    k = int(m.group(2))
    branch = "kernel_convs" if m.group(1) == "kernel" else "cate_convs"
    part = {0: "conv", 1: "gn"}.get(k % 3)
    if part is None or (part == "conv" and m.group(3) != "weight"):
        return f"<unexpected ins_head.{m.group(1)}_tower.{k}.{m.group(3)}>"
    return f"head.{branch}.{k // 3}.{part}.{m.group(3)}"


RULES["adelaidet"] = [
    (r"backbone\.bottom_up\.stem\.conv1\.weight", "backbone.conv1.weight"),
    (r"backbone\.bottom_up\.stem\.conv1\.norm\.(weight|bias|running_mean|running_var|num_batches_tracked)",
     r"backbone.bn1.\1"),
    (r"backbone\.bottom_up\.res([2-5])\.(\d+)\.((?:conv\d|shortcut)\.(?:weight|norm\..+))", _d2_stage),
    (r"backbone\.fpn_lateral([2-5])\.(weight|bias)", lambda m: f"neck.lateral_convs.{int(m.group(1)) - 2}.{m.group(2)}"),
    (r"backbone\.fpn_output([2-5])\.(weight|bias)", lambda m: f"neck.fpn_convs.{int(m.group(1)) - 2}.{m.group(2)}"),
    (r"ins_head\.(kernel|cate)_tower\.(\d+)\.(weight|bias)", _d2_tower),
    (r"ins_head\.kernel_pred\.(weight|bias)", r"head.kernel_pred.\1"),
    (r"ins_head\.cate_pred\.(weight|bias)", r"head.cate_pred.\1"),
    (r"mask_head\.convs_all_levels\.(\d)\.conv(\d)\.0\.weight", r"mask_feat.convs_all_levels.\1.conv\2.conv.weight"),
    (r"mask_head\.convs_all_levels\.(\d)\.conv(\d)\.1\.(weight|bias)", r"mask_feat.convs_all_levels.\1.conv\2.gn.\3"),
    (r"mask_head\.conv_pred\.0\.weight", "mask_feat.conv_pred.conv.weight"),
    (r"mask_head\.conv_pred\.1\.(weight|bias)", r"mask_feat.conv_pred.gn.\1"),
]
# detectron2 models may store the input normalisation as buffers; it sets the config.
_D2_PIXEL = ("pixel_mean", "pixel_std")


def source_state_dict(obj, where: str = "checkpoint") -> dict[str, torch.Tensor]:
    """The tensor dict inside a published checkpoint file's object."""
    if isinstance(obj, dict):
        for key in ("state_dict", "model"):
            if key in obj and isinstance(obj[key], dict):
                obj = obj[key]
                break
    if not isinstance(obj, dict) or not obj:
        raise ValueError(f"{where}: no state dict found (expected a dict with 'state_dict' or 'model')")
    out = {}
    for k, v in obj.items():
        if hasattr(v, "shape") and not isinstance(v, torch.Tensor):
            v = torch.as_tensor(v)  # detectron2 .pkl files hold numpy arrays
        if not isinstance(v, torch.Tensor):
            raise ValueError(f"{where}: entry {k!r} is a {type(v).__name__}, not a tensor")
        out[k.removeprefix("module.")] = v
    return out


def map_keys(state: dict[str, torch.Tensor], fmt: str, where: str = "checkpoint") -> tuple[dict, dict]:
    """Rename source keys to motskit keys. Returns (mapped state, extras such as detectron2
    pixel_mean/std). Raises on DCN layers, unknown keys and collisions."""
    if fmt not in RULES:
        raise ValueError(f"unknown checkpoint format {fmt!r}; known: {list(FORMATS)}")
    dcn = sorted(k for k in state if any("offset" in part for part in k.split(".")[:-1]))
    if dcn:
        raise ValueError(f"{where}: deformable convolution (DCN) layers are not supported by motskit "
                         f"({len(dcn)} offset tensors, e.g. {dcn[0]}); use a non-DCN SOLOv2 checkpoint")
    rules = [(re.compile(p + "$"), r) for p, r in RULES[fmt]]
    mapped, extras, unknown, origin = {}, {}, [], {}
    for k, v in state.items():
        if fmt == "adelaidet" and k in _D2_PIXEL:
            extras[k] = v
            continue
        for pat, repl in rules:
            m = pat.match(k)
            if m:
                new = repl(m) if callable(repl) else m.expand(repl)
                break
        else:
            unknown.append(k)
            continue
        if new.startswith("<"):
            unknown.append(k)
            continue
        if new in mapped:
            raise ValueError(f"{where}: {k!r} and {origin[new]!r} both map to {new!r}")
        mapped[new], origin[new] = v, k
    if unknown:
        raise ValueError(f"{where}: {len(unknown)} tensor(s) not used by a {fmt} SOLOv2 layout: "
                         f"{unknown[:10]}{' ...' if len(unknown) > 10 else ''}")
    return mapped, extras


def infer_config(mapped: dict[str, torch.Tensor], fmt: str, extras: dict | None = None,
                 overrides: dict | None = None, where: str = "checkpoint") -> SOLOv2Config:
    """Read the network size from the (mapped) tensors; overrides win."""
    def need(key):
        if key not in mapped:
            raise ValueError(f"{where}: missing tensor for {key!r} (is this a {fmt} SOLOv2 checkpoint?)")
        return mapped[key]

    blocks = []
    for i in range(1, 5):
        ids = {int(k.split(".")[2]) for k in mapped if k.startswith(f"backbone.layer{i}.")}
        blocks.append(max(ids) + 1 if ids else 0)
    bottleneck = "backbone.layer1.0.conv3.weight" in mapped
    depth = {((2, 2, 2, 2), False): "resnet18", ((3, 4, 6, 3), False): "resnet34",
             ((3, 4, 6, 3), True): "resnet50", ((3, 4, 23, 3), True): "resnet101"}.get((tuple(blocks), bottleneck))
    if depth is None:
        raise ValueError(f"{where}: backbone with blocks {blocks} (bottleneck={bottleneck}) is not a "
                         "ResNet-18/34/50/101")
    tower_convs = len({k for k in mapped if re.match(r"head\.kernel_convs\.\d+\.conv\.weight$", k)})
    tower_width = need("head.kernel_pred.weight").shape[1]
    standard = tower_convs == 4 and tower_width == 512
    kw = dict(
        backbone=depth, backbone_width=need("backbone.conv1.weight").shape[0],
        fpn_channels=need("neck.lateral_convs.0.weight").shape[0],
        num_classes=need("head.cate_pred.weight").shape[0],
        tower_convs=tower_convs, tower_width=tower_width,
        kernel_channels=need("head.kernel_pred.weight").shape[0],
        mask_feat_width=need("mask_feat.convs_all_levels.0.conv0.conv.weight").shape[0],
        scale_ranges=STANDARD_SCALE_RANGES if standard else LIGHT_SCALE_RANGES,
        test_scale=(1333, 800) if standard else (768, 448),
    )
    if kw["num_classes"] == 80:
        kw["label_map"] = dict(COCO_LABEL_MAP)
    if fmt == "adelaidet":
        # detectron2 + MSRA caffe-style backbone: BGR input, std 1, stride in the 1x1 conv.
        kw.update(input_format="BGR", pixel_mean=(103.53, 116.28, 123.675), pixel_std=(1.0, 1.0, 1.0),
                  stride_in_1x1=bottleneck)
        for name in _D2_PIXEL:
            if extras and name in extras:
                kw[name] = tuple(float(x) for x in extras[name].flatten())
    kw.update(overrides or {})
    return dataclasses.replace(SOLOv2Config(), **kw)


def convert_state(state: dict[str, torch.Tensor], fmt: str, overrides: dict | None = None,
                  where: str = "checkpoint") -> SOLOv2:
    """Published state dict -> loaded motskit SOLOv2 (strict)."""
    mapped, extras = map_keys(state, fmt, where)
    cfg = infer_config(mapped, fmt, extras, overrides, where)
    model = SOLOv2(cfg)
    load_strict(model, mapped, f"{where} ({fmt})")
    return model.eval()


def load_strict(model: torch.nn.Module, mapped: dict[str, torch.Tensor], where: str,
                origin: dict[str, str] | None = None, problems: list[str] | None = None) -> None:
    """Fill `model` from the renamed tensors `mapped`, strictly: every model tensor filled
    (BatchNorm's num_batches_tracked optional), no tensor left over, equal shapes; else a
    ValueError naming the offending keys (by their source names when `origin` maps them).
    problems: earlier findings of the caller (e.g. unknown source keys) to report with them."""
    name = (lambda k: origin.get(k, k)) if origin else (lambda k: k)  # noqa: E731
    target = model.state_dict()
    missing = [k for k in target if k not in mapped and not k.endswith(_OPTIONAL)]
    extra = [name(k) for k in mapped if k not in target]
    bad = [f"{name(k)}: checkpoint {tuple(mapped[k].shape)} vs model {tuple(target[k].shape)}"
           for k in mapped if k in target and mapped[k].shape != target[k].shape]
    problems = list(problems or [])
    if missing:
        problems.append(f"{len(missing)} motskit tensor(s) not filled: {missing[:10]}")
    if extra:
        problems.append(f"{len(extra)} tensor(s) with no motskit counterpart: {extra[:10]}")
    if bad:
        problems.append(f"{len(bad)} shape mismatch(es): {bad[:10]}")
    if problems:
        raise ValueError(f"{where}: " + "; ".join(problems))
    full = dict(target)
    full.update({k: v.to(target[k].dtype) for k, v in mapped.items()})
    model.load_state_dict(full, strict=True)


def load_published(path, trust: bool = False):
    """Read a published checkpoint file. weights_only loading unless trust=True (mmdet 3.x
    files carry pickled training state that only a full unpickle can read)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such checkpoint")
    if path.suffix == ".pkl":
        if not trust:
            raise ValueError(f"{path}: .pkl files need a full unpickle; rerun with --trust if you trust the file")
        import pickle

        with open(path, "rb") as f:
            return pickle.load(f, encoding="latin1")
    try:
        return torch.load(path, map_location="cpu", weights_only=not trust)
    except Exception as e:  # noqa: BLE001
        hint = "" if trust else "; if you trust the file, rerun with --trust (full unpickle)"
        raise ValueError(f"{path}: cannot read checkpoint ({e.__class__.__name__}: {str(e)[:200]}){hint}") from None


def convert_file(src, fmt: str, out, overrides: dict | None = None, trust: bool = False) -> SOLOv2:
    """Convert `src` (format `fmt`) and save a motskit checkpoint at `out`."""
    from motskit.models.solov2.checkpoint import save_segmenter

    obj = load_published(src, trust)
    model = convert_state(source_state_dict(obj, str(src)), fmt, overrides, str(src))
    meta = obj.get("meta") if isinstance(obj, dict) else None
    save_segmenter(model, out, converted_from={"format": fmt, "path": str(src),
                                               "meta": {k: str(v)[:500] for k, v in (meta or {}).items()
                                                        if k in ("mmdet_version", "CLASSES", "config", "epoch", "iter")}})
    return model
