"""motskit SOLOv2 checkpoints: {"model": state_dict, "config": dict, "classes": [...],
"motskit_version": str, ...}. Saved atomically (tmp file then rename)."""

from __future__ import annotations

import os
from pathlib import Path

import torch

import motskit
from motskit.config import from_dict, to_dict
from motskit.models.solov2.config import SOLOv2Config
from motskit.models.solov2.model import SOLOv2


def save_segmenter(model: SOLOv2, path, **extra) -> Path:
    """Write model + config + class list + version to `path` (atomic)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    cfg = model.config
    ckpt = {
        "model": {k: v.detach().cpu() for k, v in model.state_dict().items()},
        "config": to_dict(cfg),
        "classes": list(cfg.class_names),
        "motskit_version": motskit.__version__,
        **extra,
    }
    tmp = path.with_name(path.name + ".tmp")
    torch.save(ckpt, tmp)
    os.replace(tmp, path)
    return path


def load_segmenter(path, device="cpu", config_overrides: dict | None = None) -> SOLOv2:
    """Load a motskit SOLOv2 checkpoint (strict) onto `device`, in eval mode."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such checkpoint")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # noqa: BLE001 - torch raises many types for bad files
        raise ValueError(f"{path}: not a readable torch checkpoint ({e.__class__.__name__}: {e})") from None
    if not isinstance(ckpt, dict) or "model" not in ckpt or "config" not in ckpt:
        keys = sorted(ckpt)[:8] if isinstance(ckpt, dict) else type(ckpt).__name__
        raise ValueError(f"{path}: not a motskit SOLOv2 checkpoint (top-level keys {keys}); "
                         "convert published checkpoints with `motskit convert`")
    data = dict(ckpt["config"])
    data["pretrained_backbone"] = False
    if config_overrides:
        data.update(config_overrides)
    cfg = from_dict(SOLOv2Config, data, f"{path}: config")
    model = SOLOv2(cfg)
    missing, unexpected = model.load_state_dict(ckpt["model"], strict=False)
    if missing or unexpected:
        raise ValueError(f"{path}: checkpoint does not match its config: missing {missing[:5]}"
                         f"{'...' if len(missing) > 5 else ''}, unexpected {unexpected[:5]}"
                         f"{'...' if len(unexpected) > 5 else ''}")
    return model.to(device).eval()
