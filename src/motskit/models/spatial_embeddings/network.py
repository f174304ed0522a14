"""The branched ERFNet of Spatial Embeddings (shared/spec/spatial_embeddings.md §1).

Module names follow the published checkpoint's keys (spec §4), so a converted state dict
loads with plain `load_state_dict`: `encoder.initial_block`, `encoder.layers.{0..14}`,
`encoder.output_conv`, `decoders.{i}.layers.{0..5}`, `decoders.{i}.output_conv`.

Output channel order (car model, n_sigma 2): offset x, offset y, sigma x, sigma y, then one
seed channel per class -- the concat of the decoders' outputs ([2 + n_sigma], [classes]).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

BN_EPS = 1e-3


class Downsampler(nn.Module):
    """concat(conv 3x3 stride 2 -> cout - cin channels, maxpool 2x2 of the input) -> BN -> ReLU."""

    def __init__(self, cin: int, cout: int):
        super().__init__()
        self.conv = nn.Conv2d(cin, cout - cin, 3, stride=2, padding=1, bias=True)
        self.pool = nn.MaxPool2d(2, stride=2)
        self.bn = nn.BatchNorm2d(cout, eps=BN_EPS)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.relu(self.bn(torch.cat([self.conv(x), self.pool(x)], 1)))


class NonBottleneck1D(nn.Module):
    """Factorised residual block: 3x1, 1x3, BN, dilated 3x1, dilated 1x3, BN, dropout, residual."""

    def __init__(self, c: int, dropout: float, dilation: int):
        super().__init__()
        d = int(dilation)
        self.conv3x1_1 = nn.Conv2d(c, c, (3, 1), padding=(1, 0), bias=True)
        self.conv1x3_1 = nn.Conv2d(c, c, (1, 3), padding=(0, 1), bias=True)
        self.bn1 = nn.BatchNorm2d(c, eps=BN_EPS)
        self.conv3x1_2 = nn.Conv2d(c, c, (3, 1), padding=(d, 0), dilation=(d, 1), bias=True)
        self.conv1x3_2 = nn.Conv2d(c, c, (1, 3), padding=(0, d), dilation=(1, d), bias=True)
        self.bn2 = nn.BatchNorm2d(c, eps=BN_EPS)
        self.dropout = nn.Dropout2d(dropout) if dropout > 0 else None

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = F.relu(self.conv3x1_1(x))
        y = F.relu(self.bn1(self.conv1x3_1(y)))
        y = F.relu(self.conv3x1_2(y))
        y = self.bn2(self.conv1x3_2(y))
        if self.dropout is not None and self.training:
            y = self.dropout(y)
        return F.relu(y + x)


class Upsampler(nn.Module):
    """ConvTranspose 3x3 stride 2 (pad 1, output_padding 1) -> BN -> ReLU."""

    def __init__(self, cin: int, cout: int):
        super().__init__()
        self.conv = nn.ConvTranspose2d(cin, cout, 3, stride=2, padding=1, output_padding=1, bias=True)
        self.bn = nn.BatchNorm2d(cout, eps=BN_EPS)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.relu(self.bn(self.conv(x)))


class Encoder(nn.Module):
    """3 -> 128 channels at 1/8 resolution. output_conv: the unused 1x1 head of ERFNet's
    encoder-only pretraining (kept so the published state dict loads strictly)."""

    def __init__(self, out_total: int):
        super().__init__()
        self.initial_block = Downsampler(3, 16)
        layers: list[nn.Module] = [Downsampler(16, 64)]
        layers += [NonBottleneck1D(64, 0.03, 1) for _ in range(5)]
        layers.append(Downsampler(64, 128))
        for _ in range(2):
            layers += [NonBottleneck1D(128, 0.3, d) for d in (2, 4, 8, 16)]
        self.layers = nn.ModuleList(layers)
        self.output_conv = nn.Conv2d(128, out_total, 1, bias=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.initial_block(x)
        for layer in self.layers:
            x = layer(x)
        return x


class Decoder(nn.Module):
    """128 channels at 1/8 -> n_out channels at full resolution."""

    def __init__(self, n_out: int):
        super().__init__()
        self.layers = nn.ModuleList([Upsampler(128, 64), NonBottleneck1D(64, 0, 1), NonBottleneck1D(64, 0, 1),
                                     Upsampler(64, 16), NonBottleneck1D(16, 0, 1), NonBottleneck1D(16, 0, 1)])
        self.output_conv = nn.ConvTranspose2d(16, n_out, 2, stride=2, padding=0, output_padding=0, bias=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        for layer in self.layers:
            x = layer(x)
        return self.output_conv(x)


class BranchedERFNet(nn.Module):
    """Shared ERFNet encoder + one decoder per entry of `outputs` (car model: (4, 1)).

    forward: (B, 3, H, W) RGB in [0, 1], H and W divisible by 8 -> (B, sum(outputs), H, W)."""

    def __init__(self, outputs: tuple[int, ...] = (4, 1)):
        super().__init__()
        self.outputs = tuple(int(n) for n in outputs)
        self.encoder = Encoder(sum(self.outputs))
        self.decoders = nn.ModuleList([Decoder(n) for n in self.outputs])

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.shape[-1] % 8 or x.shape[-2] % 8:
            raise ValueError(f"input size {tuple(x.shape[-2:])} not divisible by 8 (pad it first)")
        feat = self.encoder(x)
        return torch.cat([d(feat) for d in self.decoders], 1)

    @torch.no_grad()
    def init_output(self, n_sigma: int) -> None:
        """Training start of spec §3: offset and sigma output weights 0, offset bias 0, sigma bias 1."""
        conv = self.decoders[0].output_conv
        conv.weight[:, 0:2 + n_sigma].zero_()
        conv.bias[0:2].zero_()
        conv.bias[2:2 + n_sigma].fill_(1.0)
