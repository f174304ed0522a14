"""SOLOv2 instance segmenter: ResNet + FPN + kernel/category head + mask-feature branch.

`forward` returns the raw outputs training computes losses from; `preprocess` turns BGR
uint8 frames into a normalised, /32-padded batch; `predict` runs the whole inference and
returns one `Detections` per frame at its original size.
"""

from __future__ import annotations

from typing import NamedTuple

import cv2
import numpy as np
import torch
from torch import nn

from motskit.data.containers import Detections
from motskit.models.backbones import FPN, ResNetBackbone
from motskit.models.solov2.config import SOLOv2Config
from motskit.models.solov2.kernel_head import KernelCateHead
from motskit.models.solov2.mask_feature import MaskFeatureBranch
from motskit.models.solov2.postprocess import postprocess


class SOLOv2Output(NamedTuple):
    """cate_preds: per level [B, C, S, S] logits; kernel_preds: per level [B, E, S, S];
    mask_feats: [B, E, H/4, W/4]."""

    cate_preds: list[torch.Tensor]
    kernel_preds: list[torch.Tensor]
    mask_feats: torch.Tensor


def keep_ratio_size(h: int, w: int, scale: tuple[int, int]) -> tuple[int, int]:
    """(new_h, new_w) of a keep-ratio resize bounded by (max long side, max short side)."""
    long_max, short_max = max(scale), min(scale)
    f = min(long_max / max(h, w), short_max / min(h, w))
    return int(h * f + 0.5), int(w * f + 0.5)


def preprocess_images(images, cfg: SOLOv2Config, device="cpu", size: tuple[int, int] | None = None):
    """BGR uint8 frames -> (normalised [B, 3, Hp, Wp] batch on `device`, metas).

    images: one (H, W, 3) array, a list of them, or a uint8 tensor [B, H, W, 3] /
    [H, W, 3]. Each frame is resized keeping its aspect ratio to `cfg.test_scale` (or to
    `size`=(h, w) exactly), converted to the configured channel order, normalised and
    zero-padded bottom/right to a multiple of 32. The resize runs on the uint8 frame with
    OpenCV's bilinear filter (what mmcv does for the published models), on the CPU. metas hold ori_shape, img_shape (resized)
    and pad_shape per frame.
    """
    device = torch.device(device)
    if isinstance(images, torch.Tensor):
        images = list(images[None] if images.dim() == 3 else images)
    elif isinstance(images, np.ndarray) and images.ndim == 3:
        images = [images]
    if len(images) == 0:
        raise ValueError("no images to preprocess")
    mean = torch.tensor(cfg.pixel_mean, device=device).view(1, 3, 1, 1)
    std = torch.tensor(cfg.pixel_std, device=device).view(1, 3, 1, 1)
    tensors, metas = [], []
    for i, im in enumerate(images):
        a = im.cpu().numpy() if isinstance(im, torch.Tensor) else np.asarray(im)
        if a.ndim != 3 or a.shape[2] != 3:
            raise ValueError(f"image {i}: expected (H, W, 3) BGR, got shape {tuple(a.shape)}")
        if a.dtype != np.uint8:
            raise ValueError(f"image {i}: expected uint8, got {a.dtype}")
        h, w = a.shape[:2]
        nh, nw = size if size is not None else keep_ratio_size(h, w, cfg.test_scale)
        if (nh, nw) != (h, w):  # on the uint8 frame, as mmcv.imrescale does (cv2 bilinear)
            a = cv2.resize(a, (nw, nh), interpolation=cv2.INTER_LINEAR)
        x = torch.from_numpy(np.ascontiguousarray(a)).to(device).permute(2, 0, 1)[None].float()
        if cfg.input_format == "RGB":
            x = x.flip(1)
        tensors.append(((x - mean) / std)[0])
        metas.append({"ori_shape": (h, w), "img_shape": (nh, nw)})
    ph = max(-(-m["img_shape"][0] // 32) * 32 for m in metas)
    pw = max(-(-m["img_shape"][1] // 32) * 32 for m in metas)
    batch = torch.zeros((len(tensors), 3, ph, pw), device=device)
    for b, x in enumerate(tensors):
        batch[b, :, :x.shape[1], :x.shape[2]] = x
        metas[b]["pad_shape"] = (ph, pw)
    return batch, metas


class SOLOv2(nn.Module):
    def __init__(self, config: SOLOv2Config | None = None):
        super().__init__()
        cfg = self.config = config or SOLOv2Config()
        self.backbone = ResNetBackbone(cfg.backbone, cfg.backbone_width, cfg.frozen_stages,
                                       cfg.norm_eval, cfg.pretrained_backbone, cfg.stride_in_1x1)
        self.neck = FPN(self.backbone.out_channels, cfg.fpn_channels, num_outs=5)
        self.head = KernelCateHead(cfg.fpn_channels, cfg.num_classes, cfg.grids, cfg.tower_convs,
                                   cfg.tower_width, cfg.kernel_channels, cfg.gn_groups, cfg.cate_prior,
                                   cfg.test_grids)
        self.mask_feat = MaskFeatureBranch(cfg.fpn_channels, cfg.mask_feat_width, cfg.kernel_channels,
                                           4, cfg.gn_groups)

    def forward(self, images: torch.Tensor) -> SOLOv2Output:
        """images: [B, 3, H, W] normalised, H and W divisible by 32."""
        if not torch.jit.is_tracing() and (images.shape[-1] % 32 or images.shape[-2] % 32):
            raise ValueError(f"input size {tuple(images.shape[-2:])} not divisible by 32")
        feats = self.neck(self.backbone(images))
        cates, kernels = self.head(feats)
        return SOLOv2Output(cates, kernels, self.mask_feat(feats[:4]))

    @property
    def device(self) -> torch.device:
        return next(self.parameters()).device

    def preprocess(self, images, device=None, size: tuple[int, int] | None = None):
        """BGR uint8 frame(s) -> (normalised /32-padded batch on `device`, metas); see
        `preprocess_images`. device defaults to the model's."""
        return preprocess_images(images, self.config, device if device is not None else self.device, size)

    @torch.no_grad()
    def predict(self, images, device=None, disjoint: bool = True, min_score: float = 0.0) -> list[Detections]:
        """BGR uint8 frame(s) -> one Detections per frame (KITTI classes, scores, bitmaps at
        the original size, disjoint for MOTS unless disjoint=False). device: where to run;
        must be the model's device (move the model with `.to(device)`). min_score: drop
        detections scoring below it (before upsampling, so tracking pays only for what it uses)."""
        if device is not None and torch.device(device) != self.device:
            dev = torch.device(device)
            if not (dev.type == self.device.type and dev.index is None):
                raise ValueError(f"model is on {self.device}, asked to predict on {dev}; "
                                 "call model.to(device) first")
        was_training = self.training
        self.eval()
        try:
            batch, metas = self.preprocess(images, device)
            out = self(batch)
            return postprocess(out.cate_preds, out.kernel_preds, out.mask_feats, metas, self.config,
                               disjoint=disjoint, min_score=min_score)
        finally:
            self.train(was_training)
