"""State of one track: last mask (box crop), centre/scale with a constant-velocity model,
embedding memory (EMA) and lifecycle counters."""

from __future__ import annotations

from dataclasses import dataclass

import math

import numpy as np

from motskit.tracking.config import ClassParams


@dataclass
class Track:
    cls: int
    crop: np.ndarray  # bool mask inside `box`
    box: np.ndarray  # int (x0, y0, x1, y1), exclusive
    area: int
    centre: tuple  # (x, y) centre of mass R(C)
    last_frame: int
    embedding: np.ndarray | None = None
    track_id: int = -1  # -1 while tentative (fewer than min_hits hits)
    hits: int = 1
    velocity: tuple | None = None  # (vx, vy) px / frame of the centre; None until 2 observations
    scale_rate: float = 1.0  # per-frame ratio of sqrt(area)
    offset: tuple = (0.0, 0.0)  # correction of the prediction while unmatched (camera motion; coast_flow)

    @property
    def size(self) -> float:
        return math.sqrt(max(self.area, 1))

    def predict(self, t: int, p: ClassParams) -> tuple[np.ndarray, float, np.ndarray]:
        """Predicted (centre, size, integer mask shift) at frame t (the single-track form of
        what Tracker._associate computes vectorised over a frame's tracks)."""
        g = min(t - self.last_frame, p.max_predict_gap)
        if not p.motion or self.velocity is None:
            return np.asarray(self.centre), self.size, np.zeros(2, dtype=np.int64)
        d = np.asarray(self.velocity) * g + np.asarray(self.offset)
        size = self.size * float(np.clip(self.scale_rate ** g, 0.5, 2.0))
        shift = np.round(d).astype(np.int64) if p.iou_motion else np.zeros(2, dtype=np.int64)
        return np.asarray(self.centre) + d, size, shift

    def coast(self, t: int, residual, gain: float) -> None:
        """Unmatched at frame t while the camera moved the others by `residual` beyond their
        prediction: move this track's prediction from frame t on by it, and add gain * residual
        to its velocity (the offset keeps the predictions of frames before t unchanged)."""
        k = t - self.last_frame
        rx, ry = float(residual[0]), float(residual[1])
        self.offset = (self.offset[0] + rx * (1.0 - gain * k), self.offset[1] + ry * (1.0 - gain * k))
        self.velocity = (self.velocity[0] + gain * rx, self.velocity[1] + gain * ry)

    def update(self, t: int, crop, box, area: int, centre, embedding, p: ClassParams) -> None:
        """Take a matched detection: mask, centre, velocity/scale EMAs, embedding EMA."""
        g = max(t - self.last_frame, 1)
        cx, cy = float(centre[0]), float(centre[1])
        vx, vy = (cx - float(self.centre[0])) / g, (cy - float(self.centre[1])) / g
        r_new = (math.sqrt(max(area, 1)) / self.size) ** (1.0 / g)
        if self.velocity is None:
            self.velocity = (vx, vy)
            self.scale_rate = r_new
        else:
            m = p.velocity_momentum
            self.velocity = (m * self.velocity[0] + (1 - m) * vx, m * self.velocity[1] + (1 - m) * vy)
            self.scale_rate = m * self.scale_rate + (1 - m) * r_new
        self.crop, self.box, self.area = crop, box, int(area)
        self.offset = (0.0, 0.0)
        self.centre = (cx, cy)
        self.last_frame = t
        self.hits += 1
        if embedding is not None:
            if self.embedding is None or p.emb_momentum == 0.0:
                self.embedding = np.asarray(embedding, dtype=np.float64)
            else:
                self.embedding = p.emb_momentum * self.embedding + (1 - p.emb_momentum) * embedding
