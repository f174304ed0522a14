"""SOLOv2 unified mask-feature branch: P2..P5 -> E channels at 1/4 input resolution.

Level 0: one conv+GN+ReLU. Level i (1..3): i blocks of {conv+GN+ReLU, 2x bilinear
upsample}; P5 first gets the coordinate channels. The four maps are summed and a 1x1
conv+GN+ReLU gives the E-channel features the dynamic kernels are applied to.
"""

from __future__ import annotations

from collections import OrderedDict

import torch
from torch import nn

from motskit.models.solov2.layers import ConvGN, add_coords


class MaskFeatureBranch(nn.Module):
    def __init__(self, in_channels: int = 256, width: int = 128, out_channels: int = 128,
                 num_levels: int = 4, gn_groups: int = 32):
        super().__init__()
        self.num_levels = num_levels
        self.convs_all_levels = nn.ModuleList()
        for i in range(num_levels):
            mods = OrderedDict()
            if i == 0:
                mods["conv0"] = ConvGN(in_channels, width, 3, gn_groups)
            for j in range(i):
                cin = (in_channels + (2 if i == num_levels - 1 else 0)) if j == 0 else width
                mods[f"conv{j}"] = ConvGN(cin, width, 3, gn_groups)
                mods[f"upsample{j}"] = nn.Upsample(scale_factor=2, mode="bilinear", align_corners=False)
            self.convs_all_levels.append(nn.Sequential(mods))
        self.conv_pred = ConvGN(width, out_channels, 1, gn_groups)

    def forward(self, feats: list[torch.Tensor]) -> torch.Tensor:
        """feats: at least P2..P5 (extra levels ignored). Returns [B, E, H/4, W/4]."""
        out = None
        for i in range(self.num_levels):
            x = feats[i]
            if i == self.num_levels - 1:
                x = add_coords(x)
            y = self.convs_all_levels[i](x)
            out = y if out is None else out + y
        return self.conv_pred(out)
