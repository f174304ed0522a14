"""Streaming multi-object tracker: one `update(detections)` call per frame.

Per class (a car never takes a pedestrian's track), detections are matched to the class's
active tracks with the Hungarian method on the similarity described in
`motskit.tracking.config`, restricted to candidate pairs (threshold, minimum IoU and the
centre-of-mass gate around a constant-velocity prediction), optionally with a cost limit
so that no poor pair is forced (`cost_limit`). Matched tracks take the detection's mask,
centre and (EMA of) embedding; unmatched detections with enough score start tracks (with
`birth_flow`, moving at the median displacement of the class's tracks just matched: the
image flow under camera motion); unmatched tracks stay matchable for `keep_alive` frames
(with `coast_flow`, moved by the median prediction error of the tracks just matched).
With embeddings on both sides, the embedding-aware rules of `motskit.tracking.config` apply
(distance veto, close pairs free of the geometric gates, re-identification up to
`reid_keep_alive`, a cost limit on the assignment); without them nothing changes. Class 10
is never tracked. Everything is deterministic: no randomness, stable orders.
"""

from __future__ import annotations

import time

import numpy as np
from pycocotools import mask as mask_utils

from motskit.data.classes import CAR, PEDESTRIAN
from motskit.data.containers import Detections
from motskit.tracking import association as A
from motskit.tracking.config import TrackerConfig
from motskit.tracking.track import Track

TRACKED = (CAR, PEDESTRIAN)


def make_id(cls: int, n: int) -> int:
    """KITTI MOTS style id class*1000 + n (n = 1, 2, ...); from the 1000th track of a class
    on, class*100000 + n, so ids stay unique across classes."""
    return cls * 1000 + n if n < 1000 else cls * 100000 + n


class Tracker:
    """Online tracker. `update()` returns the tracks reported this frame as Detections with
    ids set and disjoint masks; `reset()` starts a new sequence. After each update,
    `last_timing` holds its seconds split into `features` (mask crops, areas, centres of
    mass: touches every mask pixel), `associate` (prediction, gate, IoU, Hungarian,
    lifecycle) and `output` (the reported masks made disjoint, higher score wins)."""

    def __init__(self, config: TrackerConfig | None = None):
        self.config = config or TrackerConfig()
        self.reset()

    def reset(self) -> None:
        self.frame = -1
        self.tracks: list[Track] = []
        self.last_timing: dict = {}
        self._next = {c: 1 for c in TRACKED}

    def _new_id(self, cls: int) -> int:
        n = self._next[cls]
        self._next[cls] = n + 1
        return make_id(cls, n)

    def update(self, dets: Detections, frame: int | None = None) -> Detections:
        """Associate one frame's detections. frame: its index (default: previous + 1);
        frames must increase, a skipped index counts as a frame without detections."""
        t_start = time.perf_counter()
        t = self.frame + 1 if frame is None else int(frame)
        if t <= self.frame:
            raise ValueError(f"frame {t}: frames must increase (last was {self.frame})")
        self.frame = t
        n = len(dets)
        cfg = self.config
        ids = np.full(n, -1, dtype=np.int64)
        keep = np.zeros(n, dtype=bool)
        if n:
            for c in TRACKED:
                keep |= (dets.classes == c) & (dets.scores >= cfg.params(c).match_score)
        sel = np.flatnonzero(keep)
        crops, boxes, areas = [], np.zeros((0, 4), np.int64), np.zeros(0, np.int64)
        if len(sel):
            bm = dets.get_bitmaps()
            fboxes = A.boxes_of(dets)
            crops, boxes, areas, centres = A.frame_crops(bm, fboxes, sel)
            ok = areas > 0
            sel, crops = sel[ok], [c for c, o in zip(crops, ok) if o]
            boxes, areas, centres = boxes[ok], areas[ok], centres[ok]
        emb = dets.embeddings
        t_feat = time.perf_counter()
        for c in TRACKED:
            p = cfg.params(c)
            di = np.flatnonzero(dets.classes[sel] == c)  # positions within sel
            horizon = max(p.keep_alive, p.reid_keep_alive) if emb is not None else p.keep_alive
            tracks = [tr for tr in self.tracks if tr.cls == c and t - tr.last_frame <= horizon]
            matched_d = set()
            born_v = None
            if len(di) and tracks:
                pairs, pred = self._associate(t, p, tracks, di, sel, crops, boxes, areas, centres, emb)
                if p.birth_flow > 0:
                    born_v = self._flow(t, pairs, tracks, centres[di], p.birth_flow)
                if p.coast_flow > 0:
                    self._coast(t, p, pairs, tracks, centres[di], pred)
                for a, b in pairs:
                    k = int(di[a])
                    tr = tracks[b]
                    tr.update(t, np.ascontiguousarray(crops[k]), boxes[k].copy(), int(areas[k]), centres[k],
                              None if emb is None else emb[sel[k]], p)
                    if tr.track_id < 0 and tr.hits >= p.min_hits:
                        tr.track_id = self._new_id(c)
                    if tr.track_id >= 0:
                        ids[sel[k]] = tr.track_id
                    matched_d.add(k)
            for k in di:
                k = int(k)
                if k in matched_d or dets.scores[sel[k]] < p.birth_score:
                    continue
                tr = Track(c, np.ascontiguousarray(crops[k]), boxes[k].copy(), int(areas[k]),
                           (float(centres[k, 0]), float(centres[k, 1])), t,
                           None if emb is None else np.asarray(emb[sel[k]], dtype=np.float64), velocity=born_v)
                if p.min_hits <= 1:
                    tr.track_id = self._new_id(c)
                    ids[sel[k]] = tr.track_id
                self.tracks.append(tr)
        # drop expired tracks, and tentative ones that missed a frame
        alive = []
        for tr in self.tracks:
            p = cfg.params(tr.cls)
            if tr.track_id < 0 and tr.last_frame < t:
                continue
            life = max(p.keep_alive, p.reid_keep_alive) if tr.embedding is not None else p.keep_alive
            if t - tr.last_frame < life:
                alive.append(tr)
        self.tracks = alive
        t_assoc = time.perf_counter()
        out_idx = np.flatnonzero(ids >= 0)
        out = self._subset(dets, out_idx)
        out.ids = ids[out_idx]
        if len(out) > 1:
            out = self._disjoint(out, out_idx, sel, crops, boxes)
        t_end = time.perf_counter()
        self.last_timing = {"features": t_feat - t_start, "associate": t_assoc - t_feat, "output": t_end - t_assoc}
        return out

    @staticmethod
    def _disjoint(out: Detections, out_idx, sel, crops, boxes) -> Detections:
        """Resolve overlaps among the reported masks (higher score wins) on crops; masks left
        empty are dropped. Only masks that lose pixels are re-encoded."""
        pos = {int(s): k for k, s in enumerate(sel)}
        ks = [pos[int(i)] for i in out_idx]
        new = A.resolve_overlaps([crops[k] for k in ks], boxes[ks], out.scores)
        if not new:
            return out
        h, w = out.height, out.width
        keep = np.ones(len(out), dtype=bool)
        rles = list(out.get_rles()) if out.rles is not None else None
        bms = None if rles is not None else out.get_bitmaps().copy()
        for i, c in new.items():
            x0, y0, x1, y1 = boxes[ks[i]]
            if not c.any():
                keep[i] = False
            if rles is not None:
                full = np.zeros((h, w, 1), dtype=np.uint8, order="F")  # what pycocotools encodes
                full[y0:y1, x0:x1, 0] = c
                r = mask_utils.encode(full)[0]
                r["counts"] = r["counts"].decode("ascii")
                rles[i] = r
            else:
                bms[i] = False
                bms[i, y0:y1, x0:x1] = c
        res = Detections(h, w, out.classes, out.scores, out.ids, rles=rles, bitmaps=bms, embeddings=out.embeddings)
        return res if keep.all() else res.select(keep)

    @staticmethod
    def _coast(t, p, pairs, tracks, det_centres, pred) -> None:
        """coast_flow: the median error of the predictions of matched tracks seen in the previous
        frame moves the predictions (and velocities) of the tracks left unmatched."""
        r = Tracker._median_shift(t, pairs, tracks, det_centres, pred, p.coast_flow, moving_only=True)
        if r is None:
            return
        matched = {b for _, b in pairs}
        for b, tr in enumerate(tracks):
            if b not in matched and tr.velocity is not None:
                tr.coast(t, r, p.coast_flow_velocity)

    @staticmethod
    def _flow(t, pairs, tracks, det_centres, min_tracks):
        """Median displacement (the image flow) of the matched tracks seen in the previous
        frame, when there are at least min_tracks of them; else None."""
        was = np.array([tr.centre for tr in tracks], dtype=np.float64).reshape(len(tracks), 2)
        return Tracker._median_shift(t, pairs, tracks, det_centres, was, min_tracks)

    @staticmethod
    def _median_shift(t, pairs, tracks, det_centres, ref, min_tracks, moving_only=False):
        """Per-axis median of det_centres[a] - ref[b] over the matched pairs (a, b) whose track
        was seen in the previous frame (and has a velocity, if moving_only), when there are at
        least min_tracks of them; else None."""
        prev = [(a, b) for a, b in pairs
                if tracks[b].last_frame == t - 1 and (not moving_only or tracks[b].velocity is not None)]
        if len(prev) < min_tracks:
            return None
        d = np.sort(det_centres[[a for a, _ in prev]] - ref[[b for _, b in prev]], axis=0)  # median per axis
        m = (d[(len(d) - 1) // 2] + d[len(d) // 2]) / 2  # (np.median gives the same, 7x slower at this size)
        return (float(m[0]), float(m[1]))

    def _associate(self, t, p, tracks, di, sel, crops, boxes, areas, centres, emb):
        m = len(tracks)
        # constant-velocity prediction of centre, scale and mask shift, vectorised over tracks
        last = np.fromiter((tr.last_frame for tr in tracks), dtype=np.float64, count=m)
        gap = t - last
        tc = np.array([tr.centre for tr in tracks], dtype=np.float64).reshape(m, 2)
        ta = np.fromiter((tr.area for tr in tracks), dtype=np.float64, count=m)
        tsize = np.sqrt(np.maximum(ta, 1.0))
        has_v = np.fromiter((tr.velocity is not None for tr in tracks), dtype=bool, count=m)
        pc, psize, shift = tc, tsize, None
        if p.motion and has_v.any():
            vel = np.array([tr.velocity if tr.velocity is not None else (0.0, 0.0) for tr in tracks],
                           dtype=np.float64).reshape(m, 2)
            rate = np.fromiter((tr.scale_rate for tr in tracks), dtype=np.float64, count=m)
            g = np.minimum(gap, p.max_predict_gap)
            d = vel * g[:, None] + np.array([tr.offset for tr in tracks], dtype=np.float64).reshape(m, 2)
            pc = tc + d
            psize = tsize * np.clip(rate ** g, 0.5, 2.0)
            if p.iou_motion:
                shift = np.round(d).astype(np.int64)
        dc = centres[di]
        dist = np.sqrt(((dc[:, None, :] - pc[None, :, :]) ** 2).sum(-1))
        gi = None  # flow_fallback: tracks born in the previous frame, moved by the flow's guess
        if p.flow_fallback and shift is not None:
            once = np.fromiter((tr.hits == 1 for tr in tracks), dtype=bool, count=m)
            gi = np.flatnonzero(has_v & (gap == 1) & once)
            if len(gi):
                still = np.sqrt(((dc[:, None, :] - tc[None, gi, :]) ** 2).sum(-1))
                dist[:, gi] = np.minimum(dist[:, gi], still)
            else:
                gi = None
        dists = None
        if emb is not None:
            tem = [tr.embedding for tr in tracks]
            if all(e is not None for e in tem):
                dists = A.embedding_distance(emb[sel[di]], np.stack(tem))
        # embedding-aware rules (module docstring of motskit.tracking.config): far pairs are
        # vetoed, close pairs skip min_iou / area ratio and get a wider (or no) gate, and
        # tracks past keep_alive (kept up to reid_keep_alive) are matched by close pairs only
        close = np.zeros((len(di), m), dtype=bool)
        valid = np.ones((len(di), m), dtype=bool)
        if dists is not None:
            if p.emb_close > 0:
                close = dists <= p.emb_close
            if p.emb_max_dist > 0:
                valid &= dists <= p.emb_max_dist
        valid &= close | (gap <= p.keep_alive)[None, :]
        if p.gate:
            base = np.full(m, p.gate_base)
            if p.gate_new > 0:
                base[~has_v] = p.gate_new
            limit = psize * (base + p.gate_growth * (gap - 1))
            inside = dist <= limit[None, :]
            if close.any():
                inside |= close & ((dist <= p.emb_close_gate * limit[None, :]) if p.emb_close_gate > 0 else True)
            valid &= inside
        if p.gate_max_area_ratio > 0:
            r = areas[di][:, None] / ta[None, :]
            valid &= (r <= p.gate_max_area_ratio) & (r >= 1.0 / p.gate_max_area_ratio) | close
        tb = np.array([tr.box for tr in tracks], dtype=np.int64).reshape(m, 4)
        need = None
        if p.min_iou > 0:  # pairs that must overlap by min_iou (IoU skipped where it cannot)
            need = np.ones(m, dtype=bool) if p.min_iou_max_gap <= 0 else gap <= p.min_iou_max_gap
            need = need[None, :] & ~close
        iou = A.pairwise_iou([crops[k] for k in di], boxes[di], areas[di], [tr.crop for tr in tracks],
                             tb, ta.astype(np.int64), shift, candidates=valid,
                             at_least=None if need is None else np.where(need, p.min_iou, 0.0))
        if gi is not None:  # ... and overlapped with their unmoved mask
            iou[:, gi] = np.maximum(iou[:, gi], A.pairwise_iou(
                [crops[k] for k in di], boxes[di], areas[di], [tracks[j].crop for j in gi], tb[gi],
                ta[gi].astype(np.int64), None, candidates=valid[:, gi]))
        sim = A.similarity(p, iou, dists, dist / np.maximum(psize, 1.0)[None, :])
        valid &= sim > p.threshold
        if need is not None:
            valid &= (iou >= p.min_iou) | ~need
        return A.solve(sim, valid, p.emb_cost_limit if dists is not None else p.cost_limit), pc

    @staticmethod
    def _subset(dets: Detections, idx: np.ndarray) -> Detections:
        """dets[idx] without copying full-frame bitmaps when RLEs exist or nothing is dropped."""
        if len(idx) == len(dets):
            out = Detections(dets.height, dets.width, dets.classes, dets.scores, dets.ids.copy(),
                             rles=dets.rles, bitmaps=dets.bitmaps, embeddings=dets.embeddings)
            out._cache.update(dets._cache)
            return out
        if dets.rles is not None:
            return Detections(dets.height, dets.width, dets.classes[idx], dets.scores[idx], dets.ids[idx],
                              rles=[dets.rles[i] for i in idx],
                              embeddings=None if dets.embeddings is None else dets.embeddings[idx])
        return dets.select(idx)

