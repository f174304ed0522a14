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
                    ).astype(np.int8, copy=False)


class Tracks:
    """All tracks as columns. Positions are centres of mass (x, y) in pixels.

    obs: centre of the last observed mask (the mask is crops[k] inside boxes[k]);
    pos: obs plus the camera motion compensated since (the position state);
    log_size: log sqrt(area) of the last mask; vel, vlog: per-frame rates of pos and
    log_size (valid where has_vel).

    Each column is a view of the first len(self) rows of a buffer with spare rows, so a birth
    writes its rows in place instead of concatenating every column (keep() compacts into a
    second set of buffers and swaps): the buffers are reused, so copy a column to keep its
    values across updates. A column replaced by a whole new array (`tracks.state = ...`) is
    taken back into its buffer on the next add or keep.
    """

    _COLS = ("cls", "state", "track_id", "hits", "last_frame", "obs", "pos", "log_size", "vel", "vlog",
             "has_vel", "boxes", "areas", "has_emb")
    _SPEC = dict(cls=(np.int64, ()), state=(np.int8, ()), track_id=(np.int64, ()), hits=(np.int64, ()),
                 last_frame=(np.int64, ()), obs=(np.float64, (2,)), pos=(np.float64, (2,)),
                 log_size=(np.float64, ()), vel=(np.float64, (2,)), vlog=(np.float64, ()), has_vel=(bool, ()),
                 boxes=(np.int64, (4,)), areas=(np.int64, ()), has_emb=(bool, ()))  # emb[k] is not None

    def __init__(self, capacity: int = 64):
        self._buf = {k: np.zeros((capacity,) + s, dt) for k, (dt, s) in self._SPEC.items()}
        self._spare = None  # keep() writes into these and swaps them with _buf
        self._views = {}
        self._set_views(0)
        self.crops: list[np.ndarray] = []
        self.emb: list[np.ndarray | None] = []

    def _set_views(self, n: int) -> None:
        for k, b in self._buf.items():
            v = self._views[k] = b[:n]
            setattr(self, k, v)

    def _sync(self, n: int, need: int) -> None:
        """Buffers holding the current columns (n rows) with room for `need` rows."""
        grow = need > len(self._buf["cls"])
        cap = max(2 * len(self._buf["cls"]), need)
        for k in self._COLS:
            col, b = getattr(self, k), self._buf[k]
            if grow:
                self._buf[k] = nb = np.zeros((cap,) + b.shape[1:], b.dtype)
                nb[:n] = col
            elif col is not self._views[k]:  # replaced from outside: take it back
                b[:n] = col

    def __len__(self) -> int:
        return len(self.cls)

    def add(self, cls, t, crops, boxes, areas, centres, emb, vel=None) -> np.ndarray:
        """Append len(crops) tracks seen once at frame t (state TENTATIVE until `transition`);
        vel: (2,) initial velocity (the camera's flow) or None. Returns their rows."""
        n = len(crops)
        first = len(self)
        end = first + n
        self._sync(first, end)
        B = self._buf
        cen = np.asarray(centres, np.float64).reshape(n, 2)
        B["cls"][first:end] = cls
        B["state"][first:end] = TENTATIVE
        B["track_id"][first:end] = -1
        B["hits"][first:end] = 1
        B["last_frame"][first:end] = t
        B["obs"][first:end] = cen
        B["pos"][first:end] = cen
        B["log_size"][first:end] = 0.5 * np.log(np.maximum(np.asarray(areas, np.float64), 1.0))
        B["vel"][first:end] = 0.0 if vel is None else vel
        B["vlog"][first:end] = 0.0
        B["has_vel"][first:end] = vel is not None
        B["boxes"][first:end] = np.reshape(boxes, (n, 4))
        B["areas"][first:end] = areas
        B["has_emb"][first:end] = emb is not None
        self._set_views(end)
        self.crops += list(crops)
        self.emb += list(emb) if emb is not None else [None] * n
        return np.arange(first, end)

    def keep(self, rows: np.ndarray) -> None:
        """Keep the tracks where the bool mask `rows` (one per track) is True, in order."""
        rows = np.asarray(rows)
        if rows.dtype != bool or rows.shape != (len(self),):
            # (only a mask: the in-place compaction below relies on sorted, unique, in-range rows)
            raise ValueError(f"Tracks.keep takes a bool mask of {len(self)} tracks, got {rows.dtype} {rows.shape}")
        idx = rows.nonzero()[0]
        m = len(idx)
        spare = self._spare
        if spare is None or len(spare["cls"]) != len(self._buf["cls"]):
            spare = {k: np.zeros_like(b) for k, b in self._buf.items()}
        views = self._views
        for k, b in spare.items():  # take() by index: cheaper than a boolean index on the 2-D columns
            v = views[k] = b[:m]
            # (from the column as it is, replaced or not; idx is in range, so "clip" only skips the buffering)
            getattr(self, k).take(idx, 0, out=v, mode="clip")
            setattr(self, k, v)
        self._buf, self._spare = spare, self._buf  # the rows now live in the other buffers
        il = idx.tolist()  # list indexing with plain ints
        self.crops = [self.crops[i] for i in il]
        self.emb = [self.emb[i] for i in il]

    @property
    def size(self) -> np.ndarray:
        return np.exp(self.log_size)
