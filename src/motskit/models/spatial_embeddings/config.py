"""Config of a Spatial Embeddings segmenter (shared/spec/spatial_embeddings.md)."""

from __future__ import annotations

from dataclasses import dataclass, field

from motskit.data.classes import class_id

# PointTrack's car model: padded to 384 x 1248, threshold 0.94, min_pixel 160.
KITTI_PAD = (384, 1248)


@dataclass
class SEConfig:
    """classes: one seed channel each, in channel order. pad_to: (h, w) the input is
    edge-padded to on the right and bottom (the published model's 384 x 1248); None pads
    only to the next multiple of 8 (any image size). threshold / min_pixel: clustering."""

    classes: tuple[str, ...] = ("car",)
    n_sigma: int = field(default=2, metadata={"bounds": (1, 2)})
    pad_to: tuple[int, int] | None = KITTI_PAD
    threshold: float = field(default=0.94, metadata={"bounds": (0.5, 1.0)})
    min_pixel: int = field(default=160, metadata={"bounds": (0, None)})

    def __post_init__(self):
        self.classes = tuple(self.classes)
        if not self.classes:
            raise ValueError("classes must not be empty")
        for c in self.classes:
            class_id(c)
        if self.pad_to is not None:
            self.pad_to = tuple(int(v) for v in self.pad_to)
            if len(self.pad_to) != 2 or self.pad_to[0] % 8 or self.pad_to[1] % 8 or min(self.pad_to) <= 0:
                raise ValueError(f"pad_to must be (h, w), positive multiples of 8, got {self.pad_to}")

    @property
    def outputs(self) -> tuple[int, int]:
        """Decoder output channels: (2 + n_sigma, classes)."""
        return (2 + self.n_sigma, len(self.classes))

    @property
    def channels(self) -> int:
        return 2 + self.n_sigma + len(self.classes)
