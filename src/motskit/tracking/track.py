"""Track states and the table of all tracks (one row per track, columns as arrays).

States: TENTATIVE (fewer than min_hits hits: no id, not reported), ACTIVE (matched in the
latest frame), LOST (unmatched, still matchable), REMOVED. `transition` is the only place
that moves a track between them.
"""

from __future__ import annotations

from enum import IntEnum

import numpy as np


class State(IntEnum):
    TENTATIVE = 0
    ACTIVE = 1
    LOST = 2
    REMOVED = 3


# the states as numpy scalars for array code: numpy compares and selects with IntEnum members ~5x slower
TENTATIVE, ACTIVE, LOST, REMOVED = (np.int8(s) for s in State)


def transition(state: np.ndarray, matched: np.ndarray, hits: np.ndarray, unseen: np.ndarray,
               horizon: np.ndarray, min_hits: int) -> np.ndarray:
    """Next states after a frame. matched: the track took a detection (births count as
    matched); hits: after this frame; unseen: frames since its last detection (0 if matched);
    horizon: frames a lost track is kept.

    matched      -> ACTIVE once hits >= min_hits, else TENTATIVE
    unmatched    -> TENTATIVE: REMOVED; else LOST while unseen < horizon, then REMOVED
    """
    confirmed = hits >= min_hits
    return np.where(matched, np.where(confirmed, ACTIVE, TENTATIVE),
                    np.where((state == TENTATIVE) | (unseen >= horizon), REMOVED, LOST)
                    ).astype(np.int8)


class Tracks:
    """All tracks as columns. Positions are centres of mass (x, y) in pixels.

    obs: centre of the last observed mask (the mask is crops[k] inside boxes[k]);
    pos: obs plus the camera motion compensated since (the position state);
    log_size: log sqrt(area) of the last mask; vel, vlog: per-frame rates of pos and
    log_size (valid where has_vel).
    """

    def __init__(self):
        self.cls = np.zeros(0, np.int64)
        self.state = np.zeros(0, np.int8)
        self.track_id = np.zeros(0, np.int64)  # -1 until confirmed
        self.hits = np.zeros(0, np.int64)
        self.last_frame = np.zeros(0, np.int64)
        self.obs = np.zeros((0, 2))
        self.pos = np.zeros((0, 2))
        self.log_size = np.zeros(0)
        self.vel = np.zeros((0, 2))
        self.vlog = np.zeros(0)
        self.has_vel = np.zeros(0, bool)
        self.boxes = np.zeros((0, 4), np.int64)
        self.areas = np.zeros(0, np.int64)
        self.has_emb = np.zeros(0, bool)  # emb[k] is not None (kept as a column: one array per frame, no scan)
        self.crops: list[np.ndarray] = []
        self.emb: list[np.ndarray | None] = []

    _COLS = ("cls", "state", "track_id", "hits", "last_frame", "obs", "pos", "log_size", "vel", "vlog",
             "has_vel", "boxes", "areas", "has_emb")

    def __len__(self) -> int:
        return len(self.cls)

    def add(self, cls, t, crops, boxes, areas, centres, emb, vel=None) -> np.ndarray:
        """Append len(crops) tracks seen once at frame t (state TENTATIVE until `transition`);
        vel: (2,) initial velocity (the camera's flow) or None. Returns their rows."""
        n = len(crops)
        first = len(self)
        cen = np.asarray(centres, np.float64).reshape(n, 2)
        new = dict(cls=np.full(n, cls), state=np.full(n, TENTATIVE), track_id=np.full(n, -1), hits=np.ones(n),
                   last_frame=np.full(n, t), obs=cen, pos=cen,
                   log_size=0.5 * np.log(np.maximum(np.asarray(areas, np.float64), 1.0)),
                   vel=np.zeros((n, 2)) if vel is None else np.full((n, 2), vel, np.float64),
                   vlog=np.zeros(n), has_vel=np.full(n, vel is not None), boxes=np.reshape(boxes, (n, 4)), areas=areas,
                   has_emb=np.full(n, emb is not None))
        for k in self._COLS:  # each column keeps its dtype
            col = getattr(self, k)
            setattr(self, k, np.concatenate([col, new[k]], dtype=col.dtype, casting="unsafe"))
        self.crops += list(crops)
        self.emb += list(emb) if emb is not None else [None] * n
        return np.arange(first, first + n)

    def keep(self, rows: np.ndarray) -> None:
        idx = np.flatnonzero(rows) if rows.dtype == bool else rows
        for k in self._COLS:  # take() by index: cheaper than a boolean index on the 2-D columns
            setattr(self, k, getattr(self, k).take(idx, 0))
        il = idx.tolist()  # list indexing with plain ints
        self.crops = [self.crops[i] for i in il]
        self.emb = [self.emb[i] for i in il]

    @property
    def size(self) -> np.ndarray:
        return np.exp(self.log_size)
