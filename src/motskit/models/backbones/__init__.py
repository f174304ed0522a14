"""Backbones (ResNet C2-C5) and necks (FPN P2-P6) shared by the models."""

from motskit.models.backbones.fpn import FPN
from motskit.models.backbones.resnet import ResNetBackbone

__all__ = ["FPN", "ResNetBackbone"]
