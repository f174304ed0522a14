"""Small building blocks shared by the SOLOv2 heads."""

from __future__ import annotations

import torch
from torch import nn


class ConvGN(nn.Module):
    """conv (no bias) + GroupNorm + ReLU; names `conv`/`gn` as in mmdetection's ConvModule."""

    def __init__(self, cin: int, cout: int, kernel: int = 3, groups: int = 32):
        super().__init__()
        self.conv = nn.Conv2d(cin, cout, kernel, padding=kernel // 2, bias=False)
        self.gn = nn.GroupNorm(groups, cout)
        self.relu = nn.ReLU(inplace=True)
        nn.init.normal_(self.conv.weight, std=0.01)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.relu(self.gn(self.conv(x)))


def coord_feat(x: torch.Tensor) -> torch.Tensor:
    """(B, 2, H, W) normalised coordinates, channel 0 = x, 1 = y, each linspace(-1, 1)."""
    b, _, h, w = x.shape
    xs = torch.linspace(-1, 1, w, device=x.device, dtype=x.dtype)
    ys = torch.linspace(-1, 1, h, device=x.device, dtype=x.dtype)
    gy, gx = torch.meshgrid(ys, xs, indexing="ij")
    return torch.stack([gx, gy])[None].expand(b, 2, h, w)


def add_coords(x: torch.Tensor) -> torch.Tensor:
    """CoordConv input: x with the two coordinate channels appended."""
    return torch.cat([x, coord_feat(x)], 1)
