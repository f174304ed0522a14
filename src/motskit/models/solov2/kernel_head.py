"""SOLOv2 kernel and category branches (shared over the five pyramid levels).

Per level: append the coordinate channels (CoordConv), resize bilinearly to S x S, run the
kernel tower -> E-channel 1x1 dynamic kernels per cell; the category branch takes the same
resized feature without the coordinate channels -> C logits per cell (bias prior 0.01).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from motskit.models.solov2.layers import ConvGN, add_coords


class KernelCateHead(nn.Module):
    def __init__(self, in_channels: int = 256, num_classes: int = 2, grids=(40, 36, 24, 16, 12),
                 tower_convs: int = 2, tower_width: int = 256, kernel_channels: int = 128,
                 gn_groups: int = 32, cate_prior: float = 0.01, test_grids=None):
        super().__init__()
        self.grids = tuple(grids)
        self.test_grids = tuple(test_grids) if test_grids is not None else self.grids
        self.kernel_convs = nn.ModuleList(
            ConvGN(in_channels + 2 if i == 0 else tower_width, tower_width, 3, gn_groups)
            for i in range(tower_convs))
        self.cate_convs = nn.ModuleList(
            ConvGN(in_channels if i == 0 else tower_width, tower_width, 3, gn_groups)
            for i in range(tower_convs))
        self.kernel_pred = nn.Conv2d(tower_width, kernel_channels, 3, padding=1)
        self.cate_pred = nn.Conv2d(tower_width, num_classes, 3, padding=1)
        nn.init.normal_(self.kernel_pred.weight, std=0.01)
        nn.init.zeros_(self.kernel_pred.bias)
        nn.init.normal_(self.cate_pred.weight, std=0.01)
        nn.init.constant_(self.cate_pred.bias, -math.log((1 - cate_prior) / cate_prior))

    @staticmethod
    def level_inputs(feats: list[torch.Tensor]) -> list[torch.Tensor]:
        """P2..P6 -> the five head inputs: P2 down to P3's size, P6 up to P5's size."""
        p2, p3, p4, p5, p6 = feats
        return [F.interpolate(p2, size=p3.shape[-2:], mode="bilinear", align_corners=False),
                p3, p4, p5,
                F.interpolate(p6, size=p5.shape[-2:], mode="bilinear", align_corners=False)]

    def forward_level(self, x: torch.Tensor, grid: int) -> tuple[torch.Tensor, torch.Tensor]:
        k = F.interpolate(add_coords(x), size=(grid, grid), mode="bilinear", align_corners=False)
        c = k[:, :-2]
        for conv in self.kernel_convs:
            k = conv(k)
        for conv in self.cate_convs:
            c = conv(c)
        return self.cate_pred(c), self.kernel_pred(k)

    def forward(self, feats: list[torch.Tensor]) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
        """feats: P2..P6. Returns (cate logits [B,C,S,S] per level, kernels [B,E,S,S] per level);
        S from `grids` in training mode, from `test_grids` in eval mode."""
        cates, kernels = [], []
        for x, s in zip(self.level_inputs(feats), self.grids if self.training else self.test_grids):
            c, k = self.forward_level(x, s)
            cates.append(c)
            kernels.append(k)
        return cates, kernels
