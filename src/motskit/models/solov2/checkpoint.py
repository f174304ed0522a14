"""motskit SOLOv2 checkpoints: {"model": state_dict, "config": dict, "classes": [...],
"motskit_version": str, ...}. Saved atomically (tmp file then rename)."""

from __future__ import annotations

from pathlib import Path

import torch

import motskit
from motskit.fileio import atomic_write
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
    with atomic_write(path) as tmp:
        torch.save(ckpt, tmp)
    return path


def _read(path: Path) -> dict:
    from motskit.fileio import torch_load

    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such checkpoint")
    ckpt = torch_load(path, "SOLOv2 checkpoint")  # weights_only: tensors and plain data only
    if not isinstance(ckpt, dict) or "model" not in ckpt or "config" not in ckpt:
        keys = sorted(ckpt)[:8] if isinstance(ckpt, dict) else type(ckpt).__name__
        raise ValueError(f"{path}: not a motskit SOLOv2 checkpoint (top-level keys {keys}); "
                         "convert published checkpoints with `motskit convert`")
    return ckpt


def _few(keys) -> str:
    keys = list(keys)
    return f"{keys[:5]}{'...' if len(keys) > 5 else ''}"


def init_from_checkpoint(model: SOLOv2, path, exclude: tuple[str, ...] = ()) -> list[str]:
    """Copy the weights of a motskit SOLOv2 checkpoint into `model` (to fine-tune it, e.g.
    a converted COCO model on KINS). Strict: every tensor of the model is filled and every
    tensor of the checkpoint used, with equal shapes, except those whose names start with
    one of `exclude` (e.g. 'head.cate_pred.' for another class count), which keep
    the model's own initialisation. Returns the names of the tensors copied."""
    path = Path(path)
    src = _read(path)["model"]
    own = model.state_dict()
    skip = lambda k: any(k.startswith(p) for p in exclude)  # noqa: E731
    missing = [k for k in own if k not in src and not skip(k)]
    unexpected = [k for k in src if k not in own and not skip(k)]
    shapes = [f"{k} {tuple(src[k].shape)} vs {tuple(own[k].shape)}" for k in own
              if k in src and not skip(k) and src[k].shape != own[k].shape]
    if missing or unexpected or shapes:
        raise ValueError(f"{path}: does not fit the model being trained: missing {_few(missing)}, "
                         f"unexpected {_few(unexpected)}, shape mismatch {_few(shapes)} "
                         "(init_exclude lists name prefixes to leave at their initialisation)")
    copied = [k for k in own if not skip(k)]
    model.load_state_dict({**own, **{k: src[k] for k in copied}})
    return copied


def load_segmenter(path, device="cpu", config_overrides: dict | None = None) -> SOLOv2:
    """Load a motskit SOLOv2 checkpoint (strict) onto `device`, in eval mode."""
    path = Path(path)
    ckpt = _read(path)
    data = dict(ckpt["config"])
    data["pretrained_backbone"] = False
    if config_overrides:
        data.update(config_overrides)
    cfg = from_dict(SOLOv2Config, data, f"{path}: config")
    model = SOLOv2(cfg)
    missing, unexpected = model.load_state_dict(ckpt["model"], strict=False)
    if missing or unexpected:
        raise ValueError(f"{path}: checkpoint does not match its config: missing {_few(missing)}, "
                         f"unexpected {_few(unexpected)}")
    return model.to(device).eval()
