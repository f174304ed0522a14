"""One interface for motskit's segmenters (SOLOv2, Spatial Embeddings).

    seg = load_segmenter("model.pt", device="cpu")      # reads the checkpoint's kind
    dets = seg.predict([image_bgr], min_score=0.4)       # list[Detections], one per frame
    seg.classes, seg.device, seg.kind

A motskit checkpoint names its kind under the key "kind" ("solov2", "spatial_embeddings");
SOLOv2 checkpoints written before the key existed ({"model", "config", ...}) are SOLOv2.
"""

from __future__ import annotations

from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np
import torch

from motskit.data.containers import Detections

KINDS = ("solov2", "spatial_embeddings")


@runtime_checkable
class Segmenter(Protocol):
    """What the pipeline and eval-seg use."""

    kind: str

    @property
    def classes(self) -> tuple[str, ...]: ...

    @property
    def device(self) -> torch.device: ...

    def predict(self, images_bgr: list[np.ndarray], min_score: float = 0.0,
                disjoint: bool = True) -> list[Detections]: ...


class SOLOv2Segmenter:
    """A loaded motskit SOLOv2 model behind the Segmenter interface (`.model` is the nn.Module)."""

    kind = "solov2"

    def __init__(self, model):
        self.model = model

    @property
    def config(self):
        return self.model.config

    @property
    def classes(self) -> tuple[str, ...]:
        mots = sorted(set(self.model.config.head_to_mots().values()))
        from motskit.data.classes import CLASS_NAMES

        return tuple(CLASS_NAMES[c] for c in mots if c in CLASS_NAMES)

    @property
    def device(self) -> torch.device:
        return self.model.device

    def predict(self, images_bgr, min_score: float = 0.0, disjoint: bool = True) -> list[Detections]:
        return self.model.predict(images_bgr, disjoint=disjoint, min_score=min_score)


def checkpoint_kind(ckpt, path="checkpoint") -> str:
    """The segmenter kind of a loaded motskit checkpoint dict; ValueError for anything else."""
    if not isinstance(ckpt, dict):
        raise ValueError(f"{path}: not a motskit checkpoint (a {type(ckpt).__name__})")
    kind = ckpt.get("kind")
    if kind is not None:
        if kind not in KINDS:
            raise ValueError(f"{path}: unknown segmenter kind {kind!r}; known: {list(KINDS)}")
        return kind
    if str(ckpt.get("format", "")).startswith("motskit.pointtrack"):
        raise ValueError(f"{path}: this is a PointTrack embedder checkpoint, not a segmenter "
                         "(pass it as --embedder)")
    if "model" in ckpt and "config" in ckpt:
        return "solov2"
    keys = sorted(map(str, ckpt))[:8]
    raise ValueError(f"{path}: not a motskit segmenter checkpoint (top-level keys {keys}); "
                     "convert published checkpoints with `motskit convert`")


def read_kind(path) -> str:
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such checkpoint")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # noqa: BLE001 - torch raises many types for bad files
        raise ValueError(f"{path}: not a readable torch checkpoint ({e.__class__.__name__}: {e})") from None
    return checkpoint_kind(ckpt, path)


def load_segmenter(path, device="cpu", config_overrides: dict | None = None):
    """motskit segmenter checkpoint (any kind) -> a Segmenter on `device`, in eval mode.
    config_overrides: fields of the kind's config to override (e.g. SOLOv2 test_scale)."""
    kind = read_kind(path)
    if kind == "solov2":
        from motskit.models.solov2.checkpoint import load_segmenter as load_solov2

        return SOLOv2Segmenter(load_solov2(path, device=device, config_overrides=config_overrides))
    from motskit.models.spatial_embeddings.segmenter import load_se_segmenter

    return load_se_segmenter(path, device=device, config_overrides=config_overrides)
