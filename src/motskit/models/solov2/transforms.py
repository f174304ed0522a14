"""Training / test transforms for segmentation samples, built on torchvision.transforms.v2
so instance masks stay aligned with the image (masks are tv_tensors.Mask: nearest-neighbour
resize, same flip).

A sample is a dict: image (tv_tensors.Image uint8 (3, H, W) RGB), masks (tv_tensors.Mask
uint8 (N, H, W)), labels (int64 (N,) class indices); extra keys pass through untouched.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torchvision import tv_tensors
from torchvision.transforms import v2
from torchvision.transforms.v2 import functional as TF


def keep_ratio_size(h: int, w: int, short: int, max_long: int) -> tuple[int, int]:
    """Size after scaling (h, w) so the short side is `short` and the long side <= max_long."""
    scale = min(short / min(h, w), max_long / max(h, w))
    return max(1, int(round(h * scale))), max(1, int(round(w * scale)))


class KeepRatioResize(v2.Transform):
    """Resize keeping the aspect ratio: short side drawn uniformly from `short_sizes`
    (one value = fixed size), long side bounded by `max_long` (spec section 2)."""

    def __init__(self, short_sizes, max_long: int):
        super().__init__()
        self.short_sizes = [int(s) for s in (short_sizes if isinstance(short_sizes, (list, tuple)) else [short_sizes])]
        self.max_long = int(max_long)

    def make_params(self, flat_inputs):
        h, w = v2.query_size(flat_inputs)
        i = int(torch.randint(len(self.short_sizes), ()).item()) if len(self.short_sizes) > 1 else 0
        return {"size": keep_ratio_size(h, w, self.short_sizes[i], self.max_long)}

    def transform(self, inpt, params):
        if isinstance(inpt, (tv_tensors.Image, tv_tensors.Mask)):
            return TF.resize(inpt, list(params["size"]), antialias=True)
        return inpt

    # torchvision < 0.21 names
    _get_params = make_params
    _transform = transform


class ResizeCrop(v2.Transform):
    """KeepRatioResize followed by a random (h, w) crop, done as one crop-and-resize of the
    original so only the crop's pixels are interpolated. Where the resized frame is smaller
    than the crop, it is zero-padded bottom/right first."""

    def __init__(self, short_sizes, max_long: int, crop: tuple[int, int]):
        super().__init__()
        self.resize = KeepRatioResize(short_sizes, max_long)
        self.crop = (int(crop[0]), int(crop[1]))

    def make_params(self, flat_inputs):
        h, w = v2.query_size(flat_inputs)
        rh, rw = self.resize.make_params(flat_inputs)["size"]
        ch, cw = self.crop
        top = int(torch.randint(max(rh - ch, 0) + 1, ()).item())
        left = int(torch.randint(max(rw - cw, 0) + 1, ()).item())
        if rh < ch or rw < cw:
            return {"size": (rh, rw), "pad": (max(ch - rh, 0), max(cw - rw, 0)), "top": top, "left": left}
        sy, sx = rh / h, rw / w
        y0, y1 = int(round(top / sy)), min(h, int(round((top + ch) / sy)))
        x0, x1 = int(round(left / sx)), min(w, int(round((left + cw) / sx)))
        return {"window": (y0, x0, max(1, y1 - y0), max(1, x1 - x0))}

    def transform(self, inpt, params):
        if not isinstance(inpt, (tv_tensors.Image, tv_tensors.Mask)):
            return inpt
        ch, cw = self.crop
        if "window" in params:
            y0, x0, hh, ww = params["window"]
            return TF.resized_crop(inpt, y0, x0, hh, ww, [ch, cw], antialias=True)
        out = TF.resize(inpt, list(params["size"]), antialias=True)
        ph, pw = params["pad"]
        if ph or pw:
            out = TF.pad(out, [0, 0, pw, ph], fill=0)
        return TF.crop(out, params["top"], params["left"], ch, cw)

    _get_params = make_params
    _transform = transform


class DropEmpty(v2.Transform):
    """Remove instances whose mask became empty (after resizing away small objects)."""

    def forward(self, sample):
        m = sample["masks"]
        keep = m.flatten(1).any(1).bool() if len(m) else torch.zeros(0, dtype=torch.bool)
        if bool(keep.all()):
            return sample
        out = dict(sample)
        out["masks"] = tv_tensors.Mask(m[keep])
        out["labels"] = sample["labels"][keep]
        return out


@dataclass
class AugmentConfig:
    """Augmentation: multi-scale keep-ratio resize, optional random crop (train at a larger
    scale for the same cost per step), horizontal flip, photometric jitter."""

    short_sizes: tuple[int, ...] = (352, 384, 416, 448, 480, 512)
    max_long: int = 768
    flip_prob: float = 0.5
    brightness: float = 0.2
    contrast: float = 0.2
    saturation: float = 0.2
    hue: float = 0.02
    crop: tuple[int, int] | None = None  # (h, w) random crop of the resized frame (zero-padded bottom/right if smaller)

    def __post_init__(self):
        if self.crop is not None:
            self.crop = tuple(int(v) for v in self.crop)
            if len(self.crop) != 2 or min(self.crop) < 1:
                raise ValueError(f"augment.crop must be (h, w), got {self.crop}")


def train_transform(cfg: AugmentConfig) -> v2.Compose:
    if cfg.crop is not None:
        ops = [ResizeCrop(cfg.short_sizes, cfg.max_long, cfg.crop)]
    else:
        ops = [KeepRatioResize(cfg.short_sizes, cfg.max_long)]
    if cfg.flip_prob > 0:
        ops.append(v2.RandomHorizontalFlip(cfg.flip_prob))
    if max(cfg.brightness, cfg.contrast, cfg.saturation, cfg.hue) > 0:
        ops.append(v2.ColorJitter(cfg.brightness, cfg.contrast, cfg.saturation, cfg.hue))
    ops.append(DropEmpty())
    return v2.Compose(ops)


def test_transform(short: int, max_long: int) -> v2.Compose:
    return v2.Compose([KeepRatioResize([short], max_long), DropEmpty()])
