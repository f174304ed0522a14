"""SOLOv2 configuration: every number of the spec (shared/spec/solov2.md) as a default.

The defaults are the light-448 ResNet-34 model, the seed paper's choice. `preset(name)`
gives the published variants (r18_light, r34_light, r50_light, r50 standard) and a narrow
CPU-trainable one (tiny); configs/solov2_*.yaml mirror these presets.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from motskit.data.classes import COCO80_TO_MOTS

LIGHT_SCALE_RANGES = ((1, 56), (28, 112), (56, 224), (112, 448), (224, 896))
STANDARD_SCALE_RANGES = ((1, 96), (48, 192), (96, 384), (192, 768), (384, 2048))
IMAGENET_MEAN_RGB = (123.675, 116.28, 103.53)
IMAGENET_STD_RGB = (58.395, 57.12, 57.375)


@dataclass
class SOLOv2Config:
    """SOLOv2 network, target-assignment and test-time settings.

    Head label k (0-based, `num_classes` of them) maps to KITTI MOTS class
    `label_map[k]`; labels missing from label_map are dropped at inference. Without a
    label_map, label k is class `class_names[k]` ("car" -> 1, "pedestrian" -> 2).
    test_scale is (max long side, max short side) of the keep-ratio test resize: light
    (768, 448) turns a 1242x375 KITTI frame into 768x232 (padded to 768x256), standard
    (1333, 800) into 1333x402. test_grids: the S of each level at inference, for a model
    trained on crops and tested on whole frames (scale the grids with the input so a cell
    covers as many pixels as in training).
    """

    # backbone + neck
    backbone: str = "resnet34"
    backbone_width: int = 64          # channels of the first ResNet stage (64 = torchvision)
    pretrained_backbone: bool = False  # torchvision ImageNet weights (download, on request)
    frozen_stages: int = 1
    norm_eval: bool = True
    stride_in_1x1: bool = False       # detectron2/MSRA caffe-style Bottleneck (AdelaiDet)
    fpn_channels: int = 256
    # heads
    num_classes: int = 2
    grids: tuple[int, ...] = (40, 36, 24, 16, 12)
    strides: tuple[int, ...] = (8, 8, 16, 32, 32)
    scale_ranges: tuple[tuple[int, int], ...] = LIGHT_SCALE_RANGES
    sigma: float = 0.2                # centre-region scale (pos_scale)
    tower_convs: int = 2
    tower_width: int = 256
    kernel_channels: int = 128        # E: dynamic-kernel channels = mask-feature channels
    mask_feat_width: int = 128
    mask_stride: int = 4
    gn_groups: int = 32
    cate_prior: float = 0.01
    # classes
    class_names: tuple[str, ...] = ("car", "pedestrian")
    label_map: dict[int, int] | None = None
    # test
    test_scale: tuple[int, int] = (768, 448)
    test_grids: tuple[int, ...] | None = None  # grids at inference (None: `grids`); no weight depends on S
    nms_pre: int = 500
    score_thr: float = 0.1
    mask_thr: float = 0.5
    update_thr: float = 0.05
    kernel: str = "gaussian"
    sigma_nms: float = 2.0
    max_per_img: int = 100
    # input normalisation
    input_format: str = "RGB"         # channel order the network expects
    pixel_mean: tuple[float, float, float] = IMAGENET_MEAN_RGB
    pixel_std: tuple[float, float, float] = IMAGENET_STD_RGB

    def __post_init__(self):
        n = len(self.grids)
        if not (len(self.strides) == len(self.scale_ranges) == n == 5):
            raise ValueError(f"grids/strides/scale_ranges need 5 levels, got "
                             f"{len(self.grids)}/{len(self.strides)}/{len(self.scale_ranges)}")
        if self.test_grids is not None:
            self.test_grids = tuple(int(g) for g in self.test_grids)
            if len(self.test_grids) != n:
                raise ValueError(f"test_grids needs {n} levels, got {len(self.test_grids)}")
        if self.kernel not in ("gaussian", "linear"):
            raise ValueError(f"kernel must be 'gaussian' or 'linear', got {self.kernel!r}")
        if self.input_format not in ("RGB", "BGR"):
            raise ValueError(f"input_format must be RGB or BGR, got {self.input_format!r}")
        for name in ("tower_width", "mask_feat_width", "kernel_channels"):
            if getattr(self, name) % self.gn_groups:
                raise ValueError(f"{name}={getattr(self, name)} not divisible by gn_groups={self.gn_groups}")
        if self.label_map is not None:
            self.label_map = {int(k): int(v) for k, v in self.label_map.items()}
            bad = [k for k in self.label_map if not 0 <= k < self.num_classes]
            if bad:
                raise ValueError(f"label_map keys {bad} outside 0..{self.num_classes - 1}")
        elif len(self.class_names) != self.num_classes:
            raise ValueError(f"{len(self.class_names)} class_names for num_classes={self.num_classes}; "
                             "give a label_map")

    def head_to_mots(self) -> dict[int, int]:
        """Head label (0-based) -> KITTI MOTS class id; labels not in it are dropped."""
        if self.label_map is not None:
            return dict(self.label_map)
        from motskit.data.classes import class_id

        return {k: class_id(n) for k, n in enumerate(self.class_names)}


_PRESETS: dict[str, dict] = {
    "r18_light": dict(backbone="resnet18"),
    "r34_light": dict(backbone="resnet34"),
    "r50_light": dict(backbone="resnet50"),
    "r50": dict(backbone="resnet50", scale_ranges=STANDARD_SCALE_RANGES, tower_convs=4,
                tower_width=512, kernel_channels=256, test_scale=(1333, 800)),
    # Narrow R18 for CPU training (about 1.4M parameters, well under 25 MB).
    "tiny": dict(backbone="resnet18", backbone_width=16, frozen_stages=-1, norm_eval=False,
                 fpn_channels=64, tower_width=64, kernel_channels=64, mask_feat_width=64),
}
PRESETS = tuple(_PRESETS)
COCO_LABEL_MAP = dict(COCO80_TO_MOTS)  # person -> pedestrian; car, bus, truck -> car


def preset(name: str, **overrides) -> SOLOv2Config:
    """A named variant ('r18_light', 'r34_light' (the paper's), 'r50_light', 'r50', 'tiny')."""
    key = name.removeprefix("solov2_")
    if key not in _PRESETS:
        raise ValueError(f"unknown SOLOv2 preset {name!r}; known: {list(_PRESETS)}")
    return dataclasses.replace(SOLOv2Config(), **{**_PRESETS[key], **overrides})


def coco_head(cfg: SOLOv2Config) -> SOLOv2Config:
    """The same network with an 80-class COCO head mapped onto car/pedestrian."""
    return dataclasses.replace(cfg, num_classes=80, label_map=dict(COCO_LABEL_MAP))


__all__ = ["SOLOv2Config", "preset", "coco_head", "PRESETS", "COCO_LABEL_MAP",
           "LIGHT_SCALE_RANGES", "STANDARD_SCALE_RANGES"]
