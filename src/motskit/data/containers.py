"""Typed containers that the stages pass to each other.

`Detections` holds one frame's instances. Masks live as RLEs (compact, what files hold and
what mask IoU is fast on) and/or bitmaps (what models and point clouds need); each is
derived from the other on first use and cached. Boxes, areas and centres of mass are
derived the same way.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from motskit.data import masks as mk


@dataclass
class Detections:
    """Instances of one frame.

    height, width: image size. classes: KITTI MOTS class ids (1 car, 2 pedestrian,
    10 ignore). ids: track ids, -1 where not yet tracked. scores: confidences in [0, 1]
    (1 for ground truth). embeddings: optional (N, D) appearance vectors.
    """

    height: int
    width: int
    classes: np.ndarray
    scores: np.ndarray
    ids: np.ndarray
    rles: list[dict] | None = None
    bitmaps: np.ndarray | None = None
    embeddings: np.ndarray | None = None
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self):
        self.classes = np.asarray(self.classes, dtype=np.int64).reshape(-1)
        n = len(self.classes)
        self.scores = np.asarray(self.scores, dtype=np.float32).reshape(-1)
        self.ids = np.asarray(self.ids, dtype=np.int64).reshape(-1)
        if self.rles is None and self.bitmaps is None:
            raise ValueError("Detections needs rles or bitmaps")
        if self.bitmaps is not None:
            self.bitmaps = np.asarray(self.bitmaps, dtype=bool)
            if self.bitmaps.shape != (n, self.height, self.width):
                raise ValueError(
                    f"bitmaps shape {self.bitmaps.shape} != {(n, self.height, self.width)}"
                )
        if self.rles is not None and len(self.rles) != n:
            raise ValueError(f"{len(self.rles)} rles for {n} classes")
        if len(self.scores) != n or len(self.ids) != n:
            raise ValueError(f"scores ({len(self.scores)}) / ids ({len(self.ids)}) != {n}")
        if self.embeddings is not None and len(self.embeddings) != n:
            raise ValueError(f"{len(self.embeddings)} embeddings for {n} instances")

    @classmethod
    def empty(cls, height: int, width: int) -> "Detections":
        return cls(height, width, np.zeros(0), np.zeros(0), np.zeros(0), rles=[])

    @classmethod
    def from_bitmaps(cls, bitmaps, classes, scores=None, ids=None, embeddings=None):
        bitmaps = np.asarray(bitmaps, dtype=bool)
        n, h, w = bitmaps.shape
        scores = np.ones(n) if scores is None else scores
        ids = np.full(n, -1) if ids is None else ids
        return cls(h, w, classes, scores, ids, bitmaps=bitmaps, embeddings=embeddings)

    def __len__(self) -> int:
        return len(self.classes)

    def get_rles(self) -> list[dict]:
        if self.rles is None:
            self.rles = mk.encode(self.bitmaps) if len(self) else []
        return self.rles

    def get_bitmaps(self) -> np.ndarray:
        if self.bitmaps is None:
            self.bitmaps = mk.decode(self.get_rles(), (self.height, self.width))
        return self.bitmaps

    @property
    def areas(self) -> np.ndarray:
        if "areas" not in self._cache:
            self._cache["areas"] = mk.rle_area(self.get_rles())
        return self._cache["areas"]

    @property
    def boxes(self) -> np.ndarray:
        """(N, 4) float32 (x0, y0, x1, y1), exclusive upper bound."""
        if "boxes" not in self._cache:
            self._cache["boxes"] = mk.rle_boxes(self.get_rles())
        return self._cache["boxes"]

    @property
    def centres(self) -> np.ndarray:
        """(N, 2) float32 centres of mass (x, y)."""
        if "centres" not in self._cache:
            self._cache["centres"] = mk.mask_centres(self.get_bitmaps())
        return self._cache["centres"]

    def select(self, index) -> "Detections":
        """Subset by boolean mask or integer index array (keeps caches consistent)."""
        idx = np.arange(len(self))[index]
        return Detections(
            self.height,
            self.width,
            self.classes[idx],
            self.scores[idx],
            self.ids[idx],
            rles=None if self.rles is None else [self.rles[i] for i in idx],
            bitmaps=None if self.bitmaps is None else self.bitmaps[idx],
            embeddings=None if self.embeddings is None else self.embeddings[idx],
        )

    def disjoint(self) -> "Detections":
        """Masks made pairwise disjoint (higher score wins); masks left empty are dropped."""
        if len(self) <= 1:
            return self.select(self.areas > 0)
        bm = mk.make_disjoint(self.get_bitmaps(), self.scores)
        out = Detections(
            self.height, self.width, self.classes, self.scores, self.ids,
            bitmaps=bm, embeddings=self.embeddings,
        )
        return out.select(bm.reshape(len(bm), -1).any(axis=1))


@dataclass
class Sequence:
    """A sequence of per-frame Detections (frame index -> Detections), with its size."""

    name: str
    height: int
    width: int
    frames: dict[int, Detections]
    num_frames: int

    def frame(self, t: int) -> Detections:
        return self.frames.get(t) or Detections.empty(self.height, self.width)
