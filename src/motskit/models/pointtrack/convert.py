"""PointTrack's published checkpoints -> motskit checkpoints (shared/spec/spatial_embeddings.md
§4): `best_seed_model.pthCar` (Spatial Embeddings segmenter) and `PointTrack.pthCar` (the
car embedding network). Both are torch.save dicts with the weights under
`model_state_dict`, saved from DataParallel (keys start with `module.`). The kind is
recognised from the keys: `encoder.` / `decoders.` (SE) or `point_feat.` (embedder).

The embedder maps onto a one-class (car) per-class motskit EmbeddingModel with the spec's
network (width 1, 32-d output, 64-d box code) and the "pointtrack" point cloud layout with
1000 + 500 points, so it sees PointTrack's exact inputs. Strict: every published tensor is
used, every motskit tensor filled (num_batches_tracked optional), shapes equal.
"""

from __future__ import annotations

import re
from pathlib import Path

import torch

_BN = r"(weight|bias|running_mean|running_var|num_batches_tracked)"
_CONV = r"(weight|bias)"


def _stream(src: str, dst: str, bn: bool) -> list[tuple[str, str]]:
    """conv{1,2,3} (+ conv{i}_bn) -> Sequential indices of motskit's _stream."""
    out = []
    for i, n in enumerate(src.split(",")):
        step = 3 if bn else 2
        out.append((rf"{n}\.{_CONV}", rf"{dst}.{i * step}.\1"))
        if bn:
            out.append((rf"{n}_bn\.{_BN}", rf"{dst}.{i * step + 1}.\1"))
    return out


EMBEDDER_RULES: list[tuple[str, str]] = (
    _stream("conv1,conv2,conv3", "fg_offset", True)
    + _stream("e_conv1,e_conv2,e_conv3", "fg_colour", True)
    + _stream("conv4,conv5", "head_avg", True) + [(rf"conv6\.{_CONV}", r"head_avg.6.\1")]
    + _stream("conv7,conv8", "head_max", True) + [(rf"conv9\.{_CONV}", r"head_max.6.\1")]
    + [(rf"conv_weight\.{_CONV}", r"attention.\1")]
    + [(rf"borderConv\.{a}", b) for a, b in _stream("conv1,conv2,conv3", "env_offset", False)]
    + [(rf"borderConv\.{a}", b) for a, b in _stream("e_conv1,e_conv2,e_conv3", "env_colour", False)]
    + [(rf"borderConv\.{a}", b) for a, b in _stream("t_conv1,t_conv2,t_conv3", "env_category", False)]
    + [(rf"borderConv\.{a}", b) for a, b in _stream("conv4,conv5,conv6", "env_fusion", False)]
    + [(rf"last_emb\.0\.{_CONV}", r"fusion.0.\1"), (rf"last_emb\.2\.{_CONV}", r"fusion.2.\1")]
)


def published_state(obj, where: str = "checkpoint") -> dict[str, torch.Tensor]:
    """The tensors under `model_state_dict` (or a bare state dict), `module.` removed."""
    if isinstance(obj, dict) and isinstance(obj.get("model_state_dict"), dict):
        obj = obj["model_state_dict"]
    if not isinstance(obj, dict) or not obj:
        raise ValueError(f"{where}: no state dict found (expected PointTrack's dict with 'model_state_dict')")
    out = {}
    for k, v in obj.items():
        if not isinstance(v, torch.Tensor):
            raise ValueError(f"{where}: entry {k!r} is a {type(v).__name__}, not a tensor")
        out[k.removeprefix("module.")] = v
    return out


def kind_of(state: dict) -> str:
    """'spatial_embeddings' or 'embedder' from the keys; ValueError otherwise."""
    from motskit.models.spatial_embeddings.convert import is_se_state

    if is_se_state(state):
        if any(k.startswith("point_feat.") for k in state):
            raise ValueError("checkpoint holds both Spatial Embeddings and embedding tensors")
        return "spatial_embeddings"
    if any(k.startswith("point_feat.") for k in state):
        return "embedder"
    raise ValueError(f"neither a PointTrack Spatial Embeddings nor an embedding checkpoint "
                     f"(keys start with {sorted({k.split('.')[0] for k in state})[:6]})")


def pointtrack_embedder_config():
    """EmbedderConfig of PointTrack's car embedding network with its exact inputs."""
    from motskit.models.pointtrack.config import EmbedderConfig, NetworkConfig, PointCloudConfig

    return EmbedderConfig(classes=("car",), mode="per_class",
                          points=PointCloudConfig(n_fg=1000, n_env=500, grow=0.2, offset_scale=128.0,
                                                  class_aware=False, box_norm="kitti", box_freqs=8,
                                                  shift_sigma=0.001, layout="pointtrack"),
                          net=NetworkConfig(emb_dim=32, box_dim=64, num_classes=0, width=1.0))


def convert_embedder_state(state: dict[str, torch.Tensor], where: str = "checkpoint"):
    """Published embedding state dict (module. removed) -> (EmbeddingModel, EmbedderConfig)."""
    from motskit.models.pointtrack.embedder import build_model

    cfg = pointtrack_embedder_config()
    model = build_model(cfg)
    prefix = f"nets.{model.class_ids[0]}."
    rules = [(re.compile(r"point_feat\." + p + "$"), r) for p, r in EMBEDDER_RULES]
    mapped, origin, unknown = {}, {}, []
    for k, v in state.items():
        for pat, repl in rules:
            m = pat.match(k)
            if m:
                new = prefix + m.expand(repl)
                break
        else:
            unknown.append(k)
            continue
        if new in mapped:
            raise ValueError(f"{where}: {k!r} and {origin[new]!r} both map to {new!r}")
        mapped[new], origin[new] = v, k
    from motskit.models.solov2.convert import load_strict

    load_strict(model, mapped, f"{where} (PointTrack embedder)", origin,
                [f"{len(unknown)} tensor(s) not in PointTrack's embedding layout: {unknown[:10]}"] if unknown else None)
    return model.eval(), cfg


def read_published(path) -> object:
    """torch.load with weights_only=True (the published files hold tensors and plain data)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such checkpoint")
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # noqa: BLE001 - torch raises many types for bad files
        raise ValueError(f"{path}: cannot read checkpoint ({e.__class__.__name__}: {str(e)[:300]})") from None


def convert_pointtrack_file(src, out, overrides: dict | None = None) -> dict:
    """Convert a published PointTrack file (SE or embedder) and save a motskit checkpoint at
    `out`. Returns {"kind", "out", "parameters", "config"}."""
    obj = read_published(src)
    state = published_state(obj, str(src))
    kind = kind_of(state)
    meta = {"format": "pointtrack", "path": str(src)}
    if isinstance(obj, dict) and "epoch" in obj:
        meta["epoch"] = str(obj["epoch"])[:50]
    if kind == "spatial_embeddings":
        from motskit.models.spatial_embeddings.convert import convert_se_state
        from motskit.models.spatial_embeddings.segmenter import save_se_checkpoint

        net, cfg = convert_se_state(state, str(src), overrides)
        save_se_checkpoint(net, cfg, out, converted_from=meta)
        n = sum(p.numel() for p in net.parameters())
    else:
        if overrides:
            raise ValueError("--set applies to Spatial Embeddings files only")
        from motskit.models.pointtrack.embedder import save_checkpoint

        model, cfg = convert_embedder_state(state, str(src))
        save_checkpoint(out, model, cfg, extra={"converted_from": meta})
        n = sum(p.numel() for p in model.parameters())
    return {"kind": kind, "out": str(out), "parameters": n, "config": cfg}
