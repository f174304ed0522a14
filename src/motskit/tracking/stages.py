"""Association as a list of named stages.

Each stage matches the detections it takes against the tracks still unmatched, with the
Hungarian method on a cost made of named terms and restricted by gates:

    terms:  embedding   s * (o - D)          D = distance to the track's embedding memory
            mask_iou    w * IoU(det, reference mask)
    gates:  sim > threshold; normalised centre distance |det centre - reference centre| /
            reference size <= the stage's limit; area ratio to the reference size; with
            embeddings: D <= max_dist, and a "close" pair (D <= close) skips the geometric
            gates and may re-identify a track kept past keep_alive (up to reid_keep_alive)
    limit:  with embeddings, a pair must cost (-sim) less than appearance.cost_limit
            against leaving both unmatched (without them -sim <= 0: no limit needed)

The reference of a track is its prediction (centre, size and motion-shifted mask) or, for the
recovery stage, its last observation moved only by the camera motion compensated since.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from motskit.tracking import association as A
from motskit.tracking.config import TrackerConfig
from motskit.tracking.track import State


@dataclass(frozen=True)
class Stage:
    name: str
    dets: str  # "confident" (score >= birth_score), "low" (below it) or "left" (any not yet matched)
    tracks: tuple  # states of the (still unmatched) tracks it takes
    reference: str  # "predicted" or "last"
    gate: str  # its centre limit: "centre" (Gate.centre) or "recovery" (the class's recovery)


STAGES = (
    Stage("confident", "confident", (State.TENTATIVE, State.ACTIVE, State.LOST), "predicted", "centre"),
    # after the camera motion estimated from the confident matches has moved the other tracks
    Stage("compensated", "confident", (State.TENTATIVE, State.ACTIVE, State.LOST), "predicted", "centre"),
    # ByteTrack: a low-score detection may continue a track, after the confident ones, never start one
    Stage("low-score", "low", (State.TENTATIVE, State.ACTIVE, State.LOST), "predicted", "centre"),
    # OC-SORT's recovery: a track whose prediction went wrong is looked for where it was last seen
    Stage("recovery", "left", (State.TENTATIVE, State.ACTIVE, State.LOST), "last", "recovery"),
)


_TAKES = {s.name: np.isin(np.arange(len(State)), s.tracks) for s in STAGES}


def takes(stage: Stage, states: np.ndarray) -> np.ndarray:
    """Which of the tracks (by state) the stage takes (a table lookup, not np.isin)."""
    return _TAKES[stage.name][states]


def enabled(cfg: TrackerConfig, cls: int) -> list[Stage]:
    """The stages a config runs for class cls (a stage without detections or without a gate is skipped)."""
    on = {"confident": True, "compensated": cfg.motion.cmc_min_tracks > 0, "low-score": cfg.lifecycle.birth_score > 0,
          "recovery": cfg.params(cls).recovery > 0}
    return [s for s in STAGES if on[s.name]]


@dataclass
class Dets:
    """One class's detections of a frame: box crops, int boxes, areas, centres, embeddings."""

    crops: list
    boxes: np.ndarray
    areas: np.ndarray
    centres: np.ndarray
    scores: np.ndarray
    emb: np.ndarray | None

    def take(self, k: np.ndarray) -> "Dets":
        """Detections k (increasing indices); all of them: self, without copies."""
        if len(k) == len(self.areas):
            return self
        return Dets([self.crops[i] for i in k], self.boxes[k], self.areas[k], self.centres[k], self.scores[k],
                    None if self.emb is None else self.emb[k])


@dataclass
class Refs:
    """Tracks as a stage sees them: reference centre, size and integer mask shift, plus what
    the gates need."""

    centre: np.ndarray
    size: np.ndarray
    shift: np.ndarray
    gap: np.ndarray
    has_vel: np.ndarray
    crops: list
    boxes: np.ndarray
    areas: np.ndarray
    emb: list


def near(stage: Stage, cfg: TrackerConfig, cls: int, centres, centre, size, has_vel, gap) -> np.ndarray:
    """The keep-alive and centre distance gates (Nd, Nt) of detections at `centres` and
    references at `centre` with `size`, `has_vel` and `gap` (the first gates of `cost`)."""
    g = cfg.gate
    alive = gap <= cfg.lifecycle.keep_alive
    limit = cfg.params(cls).recovery if stage.gate == "recovery" else g.centre
    if limit <= 0:
        return np.repeat(alive[None, :], len(centres), axis=0)
    dx = centres[:, 0, None] - centre[:, 0]  # per axis: a sum over an axis of 2 is slow
    dy = centres[:, 1, None] - centre[:, 1]
    dn = np.sqrt(dx * dx + dy * dy) / np.maximum(size, 1.0)
    return (dn <= (np.where(has_vel, limit, g.new) if stage.gate == "centre" and g.new > 0 else limit)) & alive


def cost(stage: Stage, cfg: TrackerConfig, cls: int, d: Dets, r: Refs, lazy: bool = False, gates=None):
    """(sim (Nd, Nt), valid (Nd, Nt), cost limit) of one stage.

    lazy: skip the mask IoU of pairs whose outcome it cannot change: alone in their row and
    column of the gates and accepted even at IoU 0 (the solve takes such a pair directly);
    their sim is then its value at IoU 0, a lower bound (iou_weight >= 0).
    gates: `near` of d and r where the caller has it already."""
    cs, g, ap = cfg.params(cls), cfg.gate, cfg.appearance
    emb_d = None
    if d.emb is not None and all(e is not None for e in r.emb):
        emb_d = A.embedding_distance(d.emb, np.stack(r.emb))
    # geometric gates: keep-alive, centre distance, area ratio
    valid = near(stage, cfg, cls, d.centres, r.centre, r.size, r.has_vel, r.gap) if gates is None else gates.copy()
    if g.area_ratio > 0 and valid.any():
        ratio = d.areas[:, None] / np.maximum(r.size ** 2, 1.0)
        valid &= (ratio <= g.area_ratio) & (ratio >= 1.0 / g.area_ratio)
    if emb_d is not None:
        if ap.close > 0:  # a close pair skips the geometric gates
            valid |= emb_d <= ap.close
        if ap.max_dist > 0:
            valid &= emb_d <= ap.max_dist
    sim0 = cs.emb_scale * (cs.emb_offset - (0.0 if emb_d is None else emb_d))  # at IoU 0 (a scalar without embeddings)
    cost_limit = ap.cost_limit if emb_d is not None else 0.0
    need = valid
    if lazy and valid.any():  # (no valid pair, as in most later stages: nothing to decide)
        decided = A.alone(valid) & (sim0 > cs.threshold)
        if cost_limit > 0:
            decided &= -sim0 < cost_limit
        need = valid & ~decided
    if need.any():
        sim = sim0 + cs.iou_weight * A.pairwise_iou(d.crops, d.boxes, d.areas, r.crops, r.boxes, r.areas, r.shift,
                                                    candidates=need)
        valid &= sim > cs.threshold
    else:  # no IoU to add: the sim at IoU 0 everywhere
        sim = np.full(valid.shape, sim0)
        valid &= sim0 > cs.threshold
    return sim, valid, cost_limit


def match(stage: Stage, cfg: TrackerConfig, cls: int, d: Dets, r: Refs, gates=None) -> list[tuple[int, int]]:
    """(detection, track) pairs of one stage, indices into d and r (gates: as in `cost`)."""
    if len(d.areas) == 0 or len(r.gap) == 0:
        return []
    sim, valid, limit = cost(stage, cfg, cls, d, r, lazy=True, gates=gates)
    return A.solve(sim, valid, limit)
