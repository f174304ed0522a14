"""ResNet-18/34/50/101 returning C2-C5, built from torchvision's residual blocks.

Module names match torchvision's ResNet (conv1, bn1, layer1..layer4), so torchvision
ImageNet weights and mmdetection-style checkpoints load without renaming. Two options go
beyond torchvision: `base_width` (channels of the first stage, 64 in the paper) makes a
narrow network that trains on a CPU, and `stride_in_1x1` moves the stride of Bottleneck
blocks onto the first 1x1 conv (detectron2 / MSRA caffe-style weights, AdelaiDet).
"""

from __future__ import annotations

import torch
from torch import nn
from torchvision.models import resnet as tvr

# depth -> (block type, blocks per stage)
ARCHS = {
    "resnet18": (tvr.BasicBlock, (2, 2, 2, 2)),
    "resnet34": (tvr.BasicBlock, (3, 4, 6, 3)),
    "resnet50": (tvr.Bottleneck, (3, 4, 6, 3)),
    "resnet101": (tvr.Bottleneck, (3, 4, 23, 3)),
}
_TV_WEIGHTS = {
    "resnet18": "ResNet18_Weights",
    "resnet34": "ResNet34_Weights",
    "resnet50": "ResNet50_Weights",
    "resnet101": "ResNet101_Weights",
}


class ResNetBackbone(nn.Module):
    """ResNet trunk; forward returns [C2, C3, C4, C5] (strides 4, 8, 16, 32).

    frozen_stages: -1 none, 0 the stem, k the stem and layer1..layerk (no gradients, BN in
    eval mode). norm_eval: keep every BatchNorm in eval mode during training (mmdetection's
    default for detection fine-tuning). pretrained: load torchvision ImageNet weights
    (downloads through torchvision's weights API; only when the user asks).
    """

    def __init__(self, name: str = "resnet34", base_width: int = 64, frozen_stages: int = 1,
                 norm_eval: bool = True, pretrained: bool = False, stride_in_1x1: bool = False):
        super().__init__()
        if name not in ARCHS:
            raise ValueError(f"unknown backbone {name!r}; known: {sorted(ARCHS)}")
        if pretrained and base_width != 64:
            raise ValueError("ImageNet weights need base_width=64")
        block, layers = ARCHS[name]
        self.name, self.frozen_stages, self.norm_eval = name, frozen_stages, norm_eval
        self.conv1 = nn.Conv2d(3, base_width, 7, 2, 3, bias=False)
        self.bn1 = nn.BatchNorm2d(base_width)
        self.relu = nn.ReLU(inplace=True)
        self.maxpool = nn.MaxPool2d(3, 2, 1)
        self.inplanes = base_width
        self.out_channels = []
        for i, n in enumerate(layers):
            planes = base_width * 2**i
            self.add_module(f"layer{i + 1}", self._make_layer(block, planes, n, 1 if i == 0 else 2,
                                                              stride_in_1x1))
            self.out_channels.append(planes * block.expansion)
        del self.inplanes
        self._init_weights()
        if pretrained:
            self.load_imagenet()
        self._freeze()

    def _make_layer(self, block, planes, blocks, stride, stride_in_1x1):
        downsample = None
        if stride != 1 or self.inplanes != planes * block.expansion:
            downsample = nn.Sequential(
                nn.Conv2d(self.inplanes, planes * block.expansion, 1, stride, bias=False),
                nn.BatchNorm2d(planes * block.expansion),
            )
        mods = [block(self.inplanes, planes, stride, downsample)]
        self.inplanes = planes * block.expansion
        mods += [block(self.inplanes, planes) for _ in range(1, blocks)]
        if stride_in_1x1 and block is tvr.Bottleneck and stride != 1:
            mods[0].conv1.stride, mods[0].conv2.stride = (stride, stride), (1, 1)
        return nn.Sequential(*mods)

    def _init_weights(self):
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")
            elif isinstance(m, nn.BatchNorm2d):
                nn.init.ones_(m.weight)
                nn.init.zeros_(m.bias)

    def load_imagenet(self):
        """Load torchvision's ImageNet weights (IMAGENET1K_V1; fc dropped)."""
        from torchvision import models

        weights = getattr(models, _TV_WEIGHTS[self.name]).IMAGENET1K_V1
        state = weights.get_state_dict(progress=False)
        state = {k: v for k, v in state.items() if not k.startswith("fc.")}
        self.load_state_dict(state, strict=True)

    def _frozen_modules(self):
        mods = []
        if self.frozen_stages >= 0:
            mods += [self.conv1, self.bn1]
        for i in range(1, self.frozen_stages + 1):
            mods.append(getattr(self, f"layer{i}"))
        return mods

    def _freeze(self):
        for m in self._frozen_modules():
            m.eval()
            for p in m.parameters():
                p.requires_grad_(False)

    def train(self, mode: bool = True):
        super().train(mode)
        self._freeze()
        if mode and self.norm_eval:
            for m in self.modules():
                if isinstance(m, nn.BatchNorm2d):
                    m.eval()
        return self

    def forward(self, x: torch.Tensor) -> list[torch.Tensor]:
        x = self.maxpool(self.relu(self.bn1(self.conv1(x))))
        outs = []
        for i in range(1, 5):
            x = getattr(self, f"layer{i}")(x)
            outs.append(x)
        return outs
