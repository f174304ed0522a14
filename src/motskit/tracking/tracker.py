"""Streaming multi-object tracker: one `update(detections)` call per frame.

Per class (a car never takes a pedestrian's track) and per frame:

    predict     every track's centre, size and mask shift (motskit.tracking.motion)
    stages      confident detections vs all tracks; camera motion from those matches moves
                the tracks left over, and the confident detections left over try them again;
                low-score detections vs the rest (ByteTrack); what is left vs tracks at their
                last observation (OC-SORT's recovery)
                (motskit.tracking.stages)
    update      matched tracks take the detection's mask, centre and embedding; motion by
                the observation-centric re-update
    births      confident detections left over start tracks (moving with the camera's flow)
    transition  every track's state (motskit.tracking.track.transition)

Class 10 is never tracked. Deterministic: no randomness, stable orders.
"""

from __future__ import annotations

import time
from itertools import chain

import numpy as np
from pycocotools import mask as mask_utils

from motskit.data.classes import CAR, PEDESTRIAN
from motskit.data.containers import Detections
from motskit.tracking import association as A
from motskit.tracking import motion, rle
from motskit.tracking import stages as S
from motskit.tracking.config import TrackerConfig
from motskit.tracking.track import ACTIVE, REMOVED, Tracks, transition

TRACKED = (CAR, PEDESTRIAN)


def make_id(cls: int, n: int) -> int:
    """KITTI MOTS style id class*1000 + n (n = 1, 2, ...); from the 1000th track of a class
    on, class*100000 + n, so ids stay unique across classes."""
    return cls * 1000 + n if n < 1000 else cls * 100000 + n


class Tracker:
    """Online tracker. `update()` returns the tracks reported this frame as Detections with
    ids set and disjoint masks; `reset()` starts a new sequence. After each update,
    `last_timing` holds its seconds split into `features` (mask crops, areas, centres of
    mass), `associate` (prediction, stages, updates, births, transitions) and `output` (the
    reported masks made disjoint, higher score wins); `last_stages` the pairs (detection
    index, track id or -1 while tentative) each stage matched."""

    def __init__(self, config: TrackerConfig | None = None):
        self.config = config or TrackerConfig()
        self.reset()

    def reset(self) -> None:
        self.frame = -1
        self.tracks = Tracks()
        self.last_timing: dict = {}
        self.last_stages: dict = {}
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
        sel = np.flatnonzero((dets.classes == CAR) | (dets.classes == PEDESTRIAN)) if n else np.zeros(0, np.int64)
        crops, boxes, areas, centres = [], np.zeros((0, 4), np.int64), np.zeros(0, np.int64), np.zeros((0, 2))
        if len(sel):
            if dets.bitmaps is None:  # from the RLEs: box crops only, no full-frame decode
                crops, boxes, areas, centres = rle.crops([dets.rles[i] for i in sel])
            else:
                crops, boxes, areas, centres = A.frame_crops(dets.bitmaps, A.boxes_of(dets), sel)
            ok = areas > 0
            if not ok.all():
                sel, crops = sel[ok], [c for c, o in zip(crops, ok) if o]
                boxes, areas, centres = boxes[ok], areas[ok], centres[ok]
        t_feat = time.perf_counter()
        emb = None if dets.embeddings is None else np.asarray(dets.embeddings, np.float64)[sel]
        frame_dets = S.Dets(crops, boxes, areas, centres, dets.scores[sel].astype(np.float64), emb)
        classes = dets.classes[sel]
        det_track = np.full(len(sel), -1)  # row of the track each detection went to
        self.last_stages = {}
        for c in TRACKED:
            di = (classes == c).nonzero()[0]
            if not len(di) and not (self.tracks.cls == c).any():
                continue
            rows, pos = self._associate(t, c, frame_dets.take(di))
            det_track[di[pos]] = rows
        ids = self._finish(t, det_track)
        out_ids = np.full(n, -1, np.int64)
        out_ids[sel] = ids
        t_assoc = time.perf_counter()
        out_idx = np.flatnonzero(out_ids >= 0)
        out = self._subset(dets, out_idx)
        out.ids = out_ids[out_idx]
        if len(out) > 1:
            out = self._disjoint(out, out_idx, sel, crops, boxes)
        t_end = time.perf_counter()
        self.last_timing = {"features": t_feat - t_start, "associate": t_assoc - t_feat, "output": t_end - t_assoc}
        return out

    def live_ids(self) -> set[int]:
        """Ids of the confirmed tracks still matchable (active or lost)."""
        T = self.tracks
        return {int(i) for i in T.track_id[(T.track_id >= 0) & (T.state != REMOVED)]}

    def predict_centres(self, track_ids, steps: int) -> dict[int, np.ndarray]:
        """{id: (steps, 2)} centres the motion model predicts for the next `steps` frames
        (camera motion compensated so far included; constant without motion.predict)."""
        T, out = self.tracks, {}
        for tid in track_ids:
            k = np.flatnonzero(T.track_id == int(tid))
            if not len(k):
                continue
            k = np.repeat(k[:1], steps)
            gap = self.frame - T.last_frame[k] + np.arange(1, steps + 1)
            if self.config.motion.predict:
                out[int(tid)] = motion.predict(T.pos[k], T.log_size[k], T.vel[k], T.vlog[k], T.has_vel[k], gap)[0]
            else:
                out[int(tid)] = T.pos[k].copy()
        return out

    def _refs(self, rows, centre, size, gap, every=False) -> S.Refs:
        """Tracks `rows` as a stage's references; every: rows are all the tracks, in order (the
        columns are passed as they are, not gathered)."""
        T = self.tracks
        if every:
            emb = T.emb[:] if T.has_emb.any() else [None] * len(T)
            return S.Refs(centre, size, np.round(centre - T.obs).astype(np.int64), gap, T.has_vel, T.crops[:],
                          T.boxes, T.areas, emb)
        rl = rows.tolist()  # list indexing with plain ints
        emb = [T.emb[i] for i in rl] if T.has_emb.any() else [None] * len(rl)
        return S.Refs(centre, size, np.round(centre - T.obs[rows]).astype(np.int64), gap, T.has_vel[rows],
                      [T.crops[i] for i in rl], T.boxes[rows], T.areas[rows], emb)

    def _predicted(self, rows, gap, every=False):
        """(displacements, sizes) of tracks `rows` (every: all tracks, in order) at `gap` frames
        after their last observation: the predicted centre is pos + displacement (displacement
        None without motion.predict)."""
        T = self.tracks
        if self.config.motion.predict:
            if every:
                return motion.predict_step(T.log_size, T.vel, T.vlog, T.has_vel, gap)
            return motion.predict_step(T.log_size[rows], T.vel[rows], T.vlog[rows], T.has_vel[rows], gap)
        return None, T.size if every else T.size[rows]

    def _associate(self, t: int, c: int, d: S.Dets):
        """Run the stages for class c, update the matched tracks, start the new ones.
        Returns (track rows, positions in d) of every detection that has a track now."""
        cfg, T = self.config, self.tracks
        rows = (T.cls == c).nonzero()[0]
        every = len(rows) == len(T)  # rows = all tracks: a stage taking all of them reads the columns as they are
        gap = t - (T.last_frame if every else T.last_frame[rows])
        step, psize = self._predicted(rows, gap, every)
        # predicted centres (a new array: the camera motion moves it)
        pc = T.pos[rows] if step is None else (T.pos if every else T.pos[rows]) + step
        free_d = np.ones(len(d.areas), bool)
        free_t = np.ones(len(rows), bool)
        confident = d.scores >= cfg.lifecycle.birth_score
        states = T.state if every else T.state[rows]  # (T.state changes in _finish only)
        took_d, took_t, flow = [], [], None
        wants = {"confident": confident, "left": free_d}
        takes = {}  # stage.tracks -> which tracks it takes (the stages share them)
        for stage in S.enabled(cfg, c):
            if stage.name == "compensated":  # camera motion from the confident matches moves the rest
                if not took_d:
                    continue  # no matches so far: no camera motion
                flow = self._camera(rows, np.concatenate(took_d), np.concatenate(took_t), gap, pc, step, d, free_t)
                if flow is None:
                    continue
            self.last_stages.setdefault(stage.name, [])
            if stage.dets not in wants:
                wants[stage.dets] = ~confident  # "low"
            a = (free_d & wants[stage.dets]).nonzero()[0]
            if not len(a):  # nothing to match: skip building its references
                continue
            tk = takes.get(stage.tracks)
            if tk is None:
                tk = takes[stage.tracks] = S.takes(stage, states)
            b = (free_t & tk).nonzero()[0]
            if not len(b):
                continue
            if len(b) == len(rows):  # all of the class's tracks: no gathers
                rb, gb, every_b = rows, gap, every
                centre, size = (pc, psize) if stage.reference == "predicted" else (T.pos[rb], T.size[rb])
            else:
                rb, gb, every_b = rows[b], gap[b], False
                centre, size = (pc[b], psize[b]) if stage.reference == "predicted" else (T.pos[rb], T.size[rb])
            gates = None
            if d.emb is None or cfg.appearance.close <= 0:  # no embedding can let a pair past the first gates
                da = d.centres if len(a) == len(d.areas) else d.centres[a]
                gates = S.near(stage, cfg, c, da, centre, size, T.has_vel if every_b else T.has_vel[rb], gb)
                if not gates.any():
                    continue  # nothing within them: skip building the stage's detections and references
            pairs = S.match(stage, cfg, c, d.take(a), self._refs(rb, centre, size, gb, every_b), gates)
            if not pairs:
                continue
            ij = np.fromiter(chain.from_iterable(pairs), np.int64, 2 * len(pairs))  # i0, j0, i1, j1, ...
            pa, pb = a[ij[0::2]], b[ij[1::2]]
            free_d[pa] = False
            free_t[pb] = False
            took_d.append(pa)
            took_t.append(pb)
            self.last_stages[stage.name].extend(zip(pa.tolist(), T.track_id[rows[pb]].tolist()))
        pa = (took_d[0] if len(took_d) == 1 else np.concatenate(took_d)) if took_d else np.zeros(0, np.int64)
        pb = (took_t[0] if len(took_t) == 1 else np.concatenate(took_t)) if took_t else np.zeros(0, np.int64)
        rpb = rows[pb]
        self._update(t, rpb, d, pa)
        born = (free_d & confident).nonzero()[0]
        if not len(born):
            return rpb, pa
        bl = born.tolist()
        new = T.add(c, t, [d.crops[k] for k in bl], d.boxes[born], d.areas[born], d.centres[born],
                    None if d.emb is None else d.emb[born], vel=flow)
        return np.concatenate([rpb, new]), np.concatenate([pa, born])

    def _camera(self, rows, pa, pb, gap, pc, step, d, free_t):
        """Camera motion from the first-stage matches of moving tracks seen in the previous
        frame; moves the tracks left unmatched (their positions and predictions pc). Returns
        the flow (for new tracks) or None."""
        T = self.tracks
        ok = (gap[pb] == 1) & T.has_vel[rows[pb]]
        pa, pb = pa[ok], pb[ok]
        est = motion.camera_motion(d.centres[pa], pc[pb], T.pos[rows[pb]], self.config.motion.cmc_min_tracks)
        if est is None:
            return None
        residual, flow = est
        f = free_t.nonzero()[0]
        r = rows[f]
        pos = motion.compensate(T.pos[r], T.has_vel[r], residual, flow)
        T.pos[r] = pos
        pc[f] = pos if step is None else pos + step[f]  # the prediction from the moved position (size unchanged)
        return flow

    def _update(self, t: int, r: np.ndarray, d: S.Dets, k: np.ndarray) -> None:
        """Tracks r take detections k: mask, centre, motion (observation-centric), embedding."""
        if not len(r):
            return
        T, cfg = self.tracks, self.config
        z, area = d.centres[k], d.areas[k]
        z_log = 0.5 * np.log(np.maximum(area, 1.0))
        T.pos[r], T.log_size[r], T.vel[r], T.vlog[r] = motion.update(
            T.pos[r], T.log_size[r], T.vel[r], T.vlog[r], T.has_vel[r], z, z_log, t - T.last_frame[r],
            cfg.motion.momentum)
        T.obs[r] = z
        T.has_vel[r] = True
        T.boxes[r] = d.boxes[k]
        T.areas[r] = area
        T.last_frame[r] = t
        T.hits[r] += 1
        rl, kl = r.tolist(), k.tolist()
        for i, j in zip(rl, kl):
            T.crops[i] = d.crops[j]  # compact copies already (frame_crops, rle.crops)
        if d.emb is not None:
            m = cfg.appearance.momentum
            for i, j in zip(rl, kl):
                e = T.emb[i]
                T.emb[i] = d.emb[j].copy() if e is None or m == 0 else m * e + (1 - m) * d.emb[j]
            T.has_emb[r] = True

    def _finish(self, t: int, det_track: np.ndarray) -> np.ndarray:
        """Transition every track; ids for the newly confirmed; -> the id of each detection."""
        T, cfg = self.tracks, self.config
        has = (det_track >= 0).nonzero()[0]
        r = det_track[has]  # the tracks that took a detection
        matched = np.zeros(len(T), bool)
        matched[r] = True
        horizon = np.where(T.has_emb, cfg.horizon(True), cfg.horizon(False))
        if cfg.lifecycle.lost_per_hit > 0:  # little evidence, short memory: a 1-frame false positive goes soon
            horizon = np.minimum(horizon, np.ceil(cfg.lifecycle.lost_per_hit * T.hits))
        T.state[:] = transition(T.state, matched, T.hits, t - T.last_frame, horizon, cfg.lifecycle.min_hits)
        for i in ((T.state == ACTIVE) & (T.track_id < 0)).nonzero()[0].tolist():
            T.track_id[i] = self._new_id(int(T.cls[i]))
        ids = np.full(len(det_track), -1, np.int64)
        ids[has] = np.where(T.state[r] == ACTIVE, T.track_id[r], -1)
        kept = T.state != REMOVED
        if not kept.all():
            T.keep(kept)
        return ids

    @staticmethod
    def _disjoint(out: Detections, out_idx, sel, crops, boxes) -> Detections:
        """Resolve overlaps among the reported masks (higher score wins) on crops; masks left
        empty are dropped. Only masks that lose pixels are re-encoded."""
        pos = {s: k for k, s in enumerate(sel.tolist())}
        ks = [pos[i] for i in out_idx.tolist()]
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

