"""Offline tracklet stitching: join a track that ends to one that starts a few frames later.

An online tracker must decide at every frame with what it has seen; when an object is
missed for a few frames and comes back outside the gate, it gets a new id. With the whole
sequence at hand (tracking from files), the new track's own first frames tell where it was
heading, so the pair can be judged from both sides: track A (last seen at frame a) and
track B of the same class (first seen at b > a, b - a <= max_gap) are joined when
A's end, extrapolated forward to b, and B's start, extrapolated back to a, each land near
the other's observation:

    err = (|end_A + v_A (b - a) - start_B| + |start_B - v_B (b - a) - end_A|) / (2 size)

with v the least-squares velocity of a track's last (A) or first (B) `fit`
observations, size the mean sqrt(mask area) of end_A and start_B, and err below
gate + growth * (b - a - 1) (the fields of TrackerConfig.stitch, one rule for both classes). Positions are first corrected for the
camera's motion: the image flow of a frame is the median displacement of the class's tracks
seen in it and the frame before (when at least min_flow of them are), accumulated over
the sequence. A track seen once takes the other side's velocity (zero if both are single).
The pairs are chosen with the Hungarian method on err (each track has at most one
predecessor and one successor), chains keep the earliest id. Deterministic.

Stitching needs only per-track observations (class, frame, centre, size), not the masks:
a streaming writer can `observe(obs, t, dets)` each frame and call `links(obs, config, n)`
at the end, then relabel every id i as `root_of(links)(i)`.
"""

from __future__ import annotations

import numpy as np

from motskit.data.classes import CAR, PEDESTRIAN
from motskit.data.containers import Detections
from motskit.tracking import association as A
from motskit.tracking import rle
from motskit.tracking.config import TrackerConfig

TRACKED = (CAR, PEDESTRIAN)


def observe(obs: dict, t: int, d: Detections) -> None:
    """Add frame t's tracked car / pedestrian masks to obs {id: [(cls, t, centre (2,), size)]}."""
    keep = np.isin(d.classes, TRACKED)
    if not keep.any():
        return
    if not keep.all():
        d = d.select(keep)
    _, _, area, cen = rle.crops(d.get_rles())  # no full-frame decode
    size = np.sqrt(np.maximum(area, 1).astype(np.float64))
    for k, i in enumerate(d.ids):
        obs.setdefault(int(i), []).append((int(d.classes[k]), t, cen[k], size[k]))


def _arrays(obs: dict) -> dict:
    """{id: (cls, t (n,), centre (n, 2), size (n,))} in frame order."""
    out = {}
    for i, lst in obs.items():
        lst = sorted(lst, key=lambda o: o[1])
        out[i] = (lst[0][0], np.array([o[1] for o in lst]), np.array([o[2] for o in lst]),
                  np.array([o[3] for o in lst]))
    return out


def _flow(obs, ids, num_frames: int, min_tracks: int) -> np.ndarray:
    """(num_frames + 1, 2) accumulated image flow: the per-axis median displacement, from
    frame t-1 to t, of the tracks seen in both (zero where fewer than min_tracks are)."""
    step = np.zeros((num_frames + 1, 2))
    if min_tracks > 0:
        per: dict[int, list] = {}
        for i in ids:
            _, ts, cs, _ = obs[i]
            nxt = np.flatnonzero(np.diff(ts) == 1)
            for k in nxt:
                per.setdefault(int(ts[k + 1]), []).append(cs[k + 1] - cs[k])
        for t, ds in per.items():
            if len(ds) >= min_tracks and t <= num_frames:
                step[t] = np.median(np.asarray(ds), axis=0)
    return np.cumsum(step, axis=0)


def _velocity(ts: np.ndarray, cs: np.ndarray):
    """Least-squares velocity (px/frame) of positions cs at frames ts; None if one frame."""
    if len(ts) < 2:
        return None
    tt = ts - ts.mean()
    return (tt[:, None] * (cs - cs.mean(0))).sum(0) / (tt ** 2).sum()


def links(observations: dict, config: TrackerConfig, num_frames: int) -> dict[int, int]:
    """{later id: earlier id} for every stitched pair, from `observe`d tracks."""
    out: dict[int, int] = {}
    p = config.stitch
    if p.max_gap <= 0:
        return out
    obs = _arrays(observations)
    for c in TRACKED:
        ids = sorted(i for i, o in obs.items() if o[0] == c)
        if len(ids) < 2:
            continue
        flow = _flow(obs, ids, num_frames, p.min_flow)
        k = p.fit
        end_t, end_c, end_s, end_v = [], [], [], []
        start_t, start_c, start_s, start_v = [], [], [], []
        for i in ids:
            _, ts, cs, ss = obs[i]
            comp = cs - flow[np.minimum(ts, num_frames)]
            end_t.append(ts[-1]); end_c.append(comp[-1]); end_s.append(ss[-1])
            end_v.append(_velocity(ts[-k:], comp[-k:]))
            start_t.append(ts[0]); start_c.append(comp[0]); start_s.append(ss[0])
            start_v.append(_velocity(ts[:k], comp[:k]))
        end_t, start_t = np.array(end_t), np.array(start_t)
        end_c, start_c = np.array(end_c), np.array(start_c)
        end_s, start_s = np.array(end_s), np.array(start_s)
        gap = start_t[None, :] - end_t[:, None]  # rows: A (ends), cols: B (starts)
        valid = (gap >= 1) & (gap <= p.max_gap)
        n = len(ids)
        err = np.full((n, n), np.inf)
        for a, b in zip(*np.nonzero(valid)):
            va = end_v[a] if end_v[a] is not None else start_v[b]
            vb = start_v[b] if start_v[b] is not None else end_v[a]
            va = np.zeros(2) if va is None else va
            vb = np.zeros(2) if vb is None else vb
            g = float(gap[a, b])
            fwd = np.linalg.norm(end_c[a] + va * g - start_c[b])
            bwd = np.linalg.norm(start_c[b] - vb * g - end_c[a])
            size = 0.5 * (end_s[a] + start_s[b])
            err[a, b] = 0.5 * (fwd + bwd) / size
        valid &= err <= p.gate + p.growth * (gap - 1)
        if p.area_ratio > 0:
            r = start_s[None, :] / end_s[:, None]
            valid &= (r <= np.sqrt(p.area_ratio)) & (r >= 1.0 / np.sqrt(p.area_ratio))
        for a, b in A.solve(-np.where(valid, err, 0.0), valid):
            out[ids[b]] = ids[a]
    return out


def stitch_links(frames: dict[int, Detections], config: TrackerConfig, num_frames: int) -> dict[int, int]:
    """{later id: earlier id} for every stitched pair of tracked frames {t: Detections}."""
    if config.stitch.max_gap <= 0:  # e.g. the pointtrack / paper presets: no masks to decode
        return {}
    obs: dict = {}
    for t in sorted(frames):
        observe(obs, t, frames[t])
    return links(obs, config, num_frames)


def root_of(links_: dict[int, int]):
    """id -> the earliest id of its chain."""
    def root(i: int) -> int:
        while i in links_:
            i = links_[i]
        return i
    return root


def stitch(frames: dict[int, Detections], config: TrackerConfig, num_frames: int) -> dict[int, Detections]:
    """The frames with stitched tracks relabelled to the earliest id of their chain."""
    lk = stitch_links(frames, config, num_frames)
    if not lk:
        return frames
    root = root_of(lk)

    out = {}
    for t, d in frames.items():
        ids = np.array([root(int(i)) for i in d.ids], dtype=np.int64)
        nd = Detections(d.height, d.width, d.classes, d.scores, ids, rles=d.rles, bitmaps=d.bitmaps,
                        embeddings=d.embeddings)
        nd._cache.update(d._cache)
        out[t] = nd
    return out
