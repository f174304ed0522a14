"""Shared helpers for the SOLOv2 model tests: tiny configs and randomised weights."""

from __future__ import annotations

import dataclasses

import torch

from motskit.models.solov2 import SOLOv2, SOLOv2Config

TINY = dict(backbone="resnet18", backbone_width=16, fpn_channels=32, tower_width=32,
            kernel_channels=32, mask_feat_width=32)


def tiny_config(**kw) -> SOLOv2Config:
    return dataclasses.replace(SOLOv2Config(), **{**TINY, **kw})


def randomised(cfg: SOLOv2Config, seed: int = 0) -> SOLOv2:
    """A model whose every tensor (incl. BN statistics, biases) is random, so a wrong key
    mapping changes the outputs."""
    torch.manual_seed(seed)
    m = SOLOv2(cfg)
    g = torch.Generator().manual_seed(seed + 1)
    with torch.no_grad():
        for name, t in m.state_dict().items():
            if name.endswith("num_batches_tracked"):
                continue
            if name.endswith("running_var"):
                t.copy_(torch.rand(t.shape, generator=g) + 0.5)
            elif name.endswith(("running_mean", "bias")):
                t.copy_(torch.randn(t.shape, generator=g) * 0.1)
            elif t.dim() == 1:  # norm weights
                t.copy_(torch.rand(t.shape, generator=g) + 0.5)
    return m.eval()
