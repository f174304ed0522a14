"""Association benchmark on real trajectories (PointTrack's KITTI MOTS test-set output), masks only.

Pseudo ground truth: PointTrack's masks with its ids split into clean tracklets wherever the id
jumps to another object. The linking rule is deliberately not a tracker's gate: two successive
appearances of an id (gap g <= 10 frames) stay one tracklet when their masks overlap
(IoU >= 0.05) or their centres of mass lie within (3 + 0.5 (g - 1)) x the larger sqrt(area)
of the two; no velocity, no prediction (`pseudo_gt`). The 3 sizes come from the data alone
(`--link-stats`, no tracker; results/association_links_jump*.json): a 2-size rule already
splits no adjacent-frame pedestrian link, and of the car links a 3-size rule splits, nearly
none (3 of 154) continues the id's previous displacement; at 1 size (the seed paper's own gate, used before) 279 did.

Detections: the pseudo-GT damaged as a detector would, by one of several damage PROFILES
(missed masks, occlusion bursts of up to 20 frames, jitter of up to 4 px with erosion /
dilation, false positives -- real masks from other frames, moved, living 1-4 frames -- whose
scores overlap the true ones), each with several seeds; ids stripped. Each tracker re-tracks
the detections (geometry only: no images) and is scored against the pseudo-GT with
motskit.eval. Two oracles output the same detections with the true ids: `oracle` keeps every
false positive (each its own id), `clean-oracle` drops them; rows give HOTA and AssA as a
fraction of the clean oracle.

Splits: TUNE sequences (benchmarks/tune_tracker.py chooses rules on them, on the TUNE_PROFILES
only) and REPORT sequences (every profile); report rows are never read while choosing.

Peers (`--peers DIR`, BoxMOT installed apart with `pip install --target DIR --no-deps
boxmot==25.0.0 filterpy==1.4.5 lapx==0.11.1 rich markdown-it-py mdurl`; motskit never imports
it): ByteTrack, OC-SORT, Deep OC-SORT (no embeddings), BoT-SORT (no ReID, no CMC), BoostTrack
(no embeddings, no CMC), HybridSORT (no embeddings, no CMC: there are no images), fed each
mask's tight box and score; a peer's output row carries its input detection's index in the
last column, so the track keeps that detection's mask. Frame rate 10. Two settings: the
package defaults (`:defaults`) and one fixed in advance for KITTI (`:kitti`: min_hits 1,
track_buffer / max_age 90, det_thresh 0.5, BoostTrack's aspect-ratio filter off).

    python benchmarks/association.py [--quick] [--split report|tune] [--profiles ...] [--seeds 0 1 2]
                                     [--peers /tmp/boxmot_site] [--timing]

Every method runs on one thread: the BLAS / OpenMP pools are set to 1 before numpy loads
(unless the environment sets them), since their idle worker threads otherwise spin on the
other core after a peer's call and inflate the CPU time of whatever is measured next.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import io
import json
import logging
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import cv2
import numpy as np
from pycocotools import mask as mask_utils

from motskit import config as cfgmod
from motskit.data import kitti_mots
from motskit.data import masks as mk
from motskit.data.containers import Detections, Sequence
from motskit.tracking import Tracker, TrackerConfig, load_tracker_config
from motskit.tracking import rle
from motskit.tracking.stitch import stitch

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))
import _harness as H  # noqa: E402

DEFAULT_ROOT = REPO.parent / "shared" / "data" / "real" / "pointtrack_kitti_mots_test"
CLASSES = {"car": 1, "pedestrian": 2}
TUNE = {"car": ["0000", "0001", "0002", "0003", "0004", "0005"],
        "pedestrian": ["0000", "0002", "0003", "0004"]}
METRICS = ("HOTA", "AssA", "DetA", "sMOTSA", "IDS", "IDF1")


@dataclass(frozen=True)
class Profile:
    miss: float  # probability a true mask is missed
    burst_prob: float  # probability a tracklet gets an occlusion burst
    burst: tuple  # (min, max) frames of a burst
    jitter: float  # sigma of the mask shift in px, clipped to +-4
    morph: float  # probability a mask is eroded or dilated by 1-2 px
    fp_rate: float  # false positives started per true mask per frame
    fp_score: tuple  # score range of false positives
    tp_score: tuple  # score range of true masks


PROFILES = {
    "light": Profile(0.05, 0.2, (2, 5), 1.0, 0.1, 0.03, (0.2, 0.6), (0.4, 1.0)),
    "occlusion": Profile(0.10, 0.5, (3, 20), 2.0, 0.2, 0.05, (0.3, 0.8), (0.35, 1.0)),
    "noisy": Profile(0.20, 0.3, (2, 10), 4.0, 0.5, 0.10, (0.3, 0.9), (0.3, 1.0)),
    "fp-heavy": Profile(0.05, 0.3, (3, 10), 2.0, 0.3, 0.20, (0.4, 0.95), (0.4, 1.0)),
}
TUNE_PROFILES = ("light", "noisy")
# Held out: defined after the default preset was frozen (2026-12-17) and never used for choosing
# anything; run only when named with --profiles. Many misses; heavy jitter and erosion /
# dilation; a detector whose true scores are low (0.1-0.7: most true masks fall below a
# tracker's birth threshold).
HELD_OUT = {
    "miss-heavy": Profile(0.35, 0.4, (2, 8), 1.0, 0.1, 0.05, (0.3, 0.8), (0.3, 1.0)),
    "jitter-heavy": Profile(0.05, 0.2, (2, 5), 6.0, 0.7, 0.05, (0.3, 0.8), (0.3, 1.0)),
    "low-scores": Profile(0.10, 0.3, (2, 8), 2.0, 0.2, 0.05, (0.1, 0.5), (0.1, 0.7)),
}
ALL_PROFILES = {**PROFILES, **HELD_OUT}  # the four first: their seeds (index in this order) are unchanged
LINK_JUMP = 3.0  # pseudo-GT link distance at a 1-frame gap, in sizes (module docstring)


# ---- data ---------------------------------------------------------------------------------


def pseudo_gt(seq: Sequence, cls: int, link_gap: int = 10, link_iou: float = 0.05, jump: float = LINK_JUMP,
              jump_growth: float = 0.5) -> Sequence:
    """Split PointTrack's ids into clean tracklets with fresh ids (cls*1000 + k, or beyond): an
    appearance continues its id's tracklet when the gap g <= link_gap and the two masks have
    IoU >= link_iou or centres within (jump + jump_growth (g - 1)) x the larger sqrt(area)."""
    last: dict[int, tuple] = {}
    k = 0
    frames = {}
    for t in sorted(seq.frames):
        d = seq.frames[t]
        _, _, area, cen = rle.crops(d.rles)
        size = np.sqrt(np.maximum(area, 1).astype(np.float64))
        ids = np.zeros(len(d), dtype=np.int64)
        for j, oid in enumerate(d.ids):
            oid = int(oid)
            prev = last.get(oid)
            link = False
            if prev is not None:
                pt, prle, pc, ps, pid = prev
                g = t - pt
                if g <= link_gap:
                    near = np.linalg.norm(cen[j] - pc) <= (jump + jump_growth * (g - 1)) * max(ps, size[j])
                    link = near or mk.rle_iou([d.rles[j]], [prle])[0, 0] >= link_iou
            if link:
                ids[j] = prev[4]
            else:
                k += 1
                ids[j] = cls * 1000 + k if k < 1000 else cls * 100000 + k
            last[oid] = (t, d.rles[j], cen[j], size[j], ids[j])
        frames[t] = Detections(d.height, d.width, d.classes, d.scores, ids, rles=list(d.rles))
    return Sequence(seq.name, seq.height, seq.width, frames, seq.num_frames)


_KERNELS = {r: cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1)) for r in (1, 2)}


def _moved(out: np.ndarray, crop: np.ndarray, box, dx: int, dy: int, morph: int) -> None:
    """Write the mask crop (inside box) into the empty frame `out` (h, w), moved by (dx, dy)
    and eroded (morph < 0) or dilated (> 0) by |morph| px."""
    h, w = out.shape
    if not crop.size:
        return
    m = 3
    c = np.pad(crop.astype(np.uint8), m)
    if morph:
        c = (cv2.dilate if morph > 0 else cv2.erode)(c, _KERNELS[abs(morph)])
    ty0, tx0 = int(box[1]) - m + dy, int(box[0]) - m + dx
    sy0, sx0 = max(0, -ty0), max(0, -tx0)
    ty1, tx1 = min(ty0 + c.shape[0], h), min(tx0 + c.shape[1], w)
    ty0, tx0 = max(ty0, 0), max(tx0, 0)
    if ty1 > ty0 and tx1 > tx0:
        out[ty0:ty1, tx0:tx1] = c[sy0:sy0 + ty1 - ty0, sx0:sx0 + tx1 - tx0] > 0


def _encode(items, h: int, w: int) -> list[dict]:
    """RLEs of [(crop, box, dx, dy, morph)], written straight into pycocotools' Fortran layout."""
    full = np.zeros((h, w, len(items)), np.uint8, order="F")
    for k, it in enumerate(items):
        _moved(full[:, :, k], *it)
    rles = mask_utils.encode(full)
    for r in rles:
        r["counts"] = r["counts"].decode("ascii")
    return rles


def disjoint(d: Detections) -> Detections:
    """d with overlaps resolved on box crops (higher score wins), empty masks dropped."""
    crops, boxes, area, _ = rle.crops(d.rles)
    keep = np.flatnonzero(area > 0)
    d = Detections(d.height, d.width, d.classes[keep], d.scores[keep], d.ids[keep], rles=[d.rles[i] for i in keep])
    if len(d) < 2:
        return d
    idx = np.arange(len(d))
    return Tracker._disjoint(d, idx, idx, [crops[i] for i in keep], boxes[keep])


def damage(gt: Sequence, cls: int, rng: np.random.Generator, p: Profile) -> Sequence:
    """Detections with true ids kept in .ids (false positives: -1 - k); the caller strips them."""
    occ: dict[int, list[int]] = {}
    for t in sorted(gt.frames):
        for oid in gt.frames[t].ids:
            occ.setdefault(int(oid), []).append(t)
    drop = set()
    for oid in sorted(occ):
        fr = occ[oid]
        if len(fr) >= p.burst[0] + 4 and rng.random() < p.burst_prob:
            n = int(rng.integers(p.burst[0], min(p.burst[1], len(fr) - 4) + 1))
            s = int(rng.integers(2, len(fr) - n - 1))
            drop.update((oid, t) for t in fr[s:s + n])
    pool = [(t, k) for t in sorted(gt.frames) for k in range(len(gt.frames[t]))]
    frames: dict[int, Detections] = {}
    fp_live: list[list] = []  # [crop, box, frames left, score, index]
    nfp = 0
    h, w = gt.height, gt.width

    def noise():
        dx, dy = np.clip(np.round(rng.normal(0, p.jitter, 2)), -4, 4).astype(int)
        morph = 0
        if rng.random() < p.morph:
            morph = int(rng.choice([-2, -1, 1, 2]))
        return int(dx), int(dy), morph

    for t in range(gt.num_frames):
        d = gt.frames.get(t)
        items, ids, scores = [], [], []
        if d is not None and len(d):
            crops, boxes, _, _ = rle.crops(d.rles)
            for k in range(len(d)):
                oid = int(d.ids[k])
                if (oid, t) in drop or rng.random() < p.miss:
                    continue
                items.append((crops[k], boxes[k], *noise()))
                ids.append(oid)
                scores.append(rng.uniform(*p.tp_score))
        n_true = 0 if d is None else len(d)
        for _ in range(int(rng.poisson(p.fp_rate * max(n_true, 1)))):
            tt, kk = pool[int(rng.integers(len(pool)))]
            src, sbox, _ = rle.crop(gt.frames[tt].rles[kk])
            moved = sbox + np.tile([int(rng.integers(-150, 151)), int(rng.integers(-40, 41))], 2)
            fp_live.append([src, moved, int(rng.integers(1, 5)), rng.uniform(*p.fp_score), nfp])
            nfp += 1
        for f in fp_live:
            items.append((f[0], f[1], *noise()))
            ids.append(-1 - f[4])
            scores.append(f[3])
            f[2] -= 1
        fp_live = [f for f in fp_live if f[2] > 0]
        if items:
            rles = _encode(items, h, w)
            keep = np.flatnonzero(mask_utils.area(rles) > 0)
            if len(keep):
                frames[t] = Detections(h, w, np.full(len(keep), cls), np.array(scores)[keep], np.array(ids)[keep],
                                       rles=[rles[i] for i in keep])
    return Sequence(gt.name, h, w, frames, gt.num_frames)


def load_class(root: Path, cls_name: str, names: list[str] | None, max_frames: int | None,
               jump: float = LINK_JUMP) -> dict[str, Sequence]:
    cls = CLASSES[cls_name]
    out = {}
    for f in sorted((root / cls_name).glob("*.txt")):
        if names is not None and f.stem not in names:
            continue
        s = kitti_mots.read_txt(f, name=f.stem)
        if max_frames is not None and s.num_frames > max_frames:
            s = Sequence(s.name, s.height, s.width, {t: d for t, d in s.frames.items() if t < max_frames}, max_frames)
        if s.frames:
            out[f.stem] = pseudo_gt(s, cls, jump=jump)
    return out


def link_stats(root: Path, cls_name: str, split: str, max_frames: int | None, jump: float = LINK_JUMP) -> dict:
    """How the pseudo-GT treats PointTrack's links between adjacent frames (data only, no
    tracker): links kept, links split, and of the splits those that continue a steady motion
    (the displacement within 0.5 x sqrt(area) of the id's previous one) -- objects moving more
    than the link rule's `jump` sizes per frame, which a motion model follows and the rule cuts."""
    kept = split_ = steady = tracklets = 0
    for name in split_names(root, cls_name, split):
        s = kitti_mots.read_txt(root / cls_name / f"{name}.txt", name=name)
        if max_frames is not None:
            s = Sequence(s.name, s.height, s.width, {t: d for t, d in s.frames.items() if t < max_frames}, max_frames)
        if not s.frames:
            continue
        g = pseudo_gt(s, CLASSES[cls_name], jump=jump)
        last: dict = {}
        for t in sorted(s.frames):
            d = s.frames[t]
            _, _, area, cen = rle.crops(d.rles)
            gid = g.frames[t].ids
            for j, oid in enumerate(d.ids.tolist()):
                p = last.get(oid)
                step = None
                if p is not None and p[0] == t - 1:
                    step = cen[j] - p[1]
                    if p[2] == gid[j]:
                        kept += 1
                    else:
                        split_ += 1
                        steady += p[3] is not None and np.linalg.norm(step - p[3]) <= 0.5 * np.sqrt(area[j])
                last[oid] = (t, cen[j], gid[j], step)
        tracklets += len({int(i) for d in g.frames.values() for i in d.ids})
    return {"class": cls_name, "split": split, "tracklets": tracklets, "adjacent_links_kept": kept,
            "adjacent_links_split": split_, "split_in_steady_motion": int(steady)}


def split_names(root: Path, cls_name: str, split: str) -> list[str]:
    names = sorted(p.stem for p in (root / cls_name).glob("*.txt"))
    return [n for n in names if (n in TUNE[cls_name]) == (split == "tune")]


def make_dets(gt: dict[str, Sequence], cls_name: str, profile: str, seed: int) -> dict[str, Sequence]:
    rng = np.random.default_rng([seed, CLASSES[cls_name], list(ALL_PROFILES).index(profile)])
    return {s: damage(gt[s], CLASSES[cls_name], rng, ALL_PROFILES[profile]) for s in gt}


# ---- trackers ------------------------------------------------------------------------------


def baseline_config() -> TrackerConfig:
    """IoU-only Hungarian: last-mask IoU > 0.3, immediate birth, keep-alive 30, no gate."""
    sim = dict(emb_scale=0.0, emb_offset=0.0, iou_weight=1.0, threshold=0.3)
    return cfgmod.from_dict(TrackerConfig, {"car": sim, "pedestrian": sim, "lifecycle": {"keep_alive": 30}})


def _stripped(d: Detections | None, h: int, w: int) -> Detections:
    if d is None:
        return Detections.empty(h, w)
    return Detections(d.height, d.width, d.classes, d.scores, np.full(len(d), -1), rles=d.rles)


def run_motskit(cfg: TrackerConfig, dets: Sequence, offline: bool = False):
    """-> (frames with ids, mean ms per frame of update from RLE input)."""
    tr = Tracker(cfg)
    out, dt = {}, 0.0
    for t in range(dets.num_frames):
        inp = _stripped(dets.frames.get(t), dets.height, dets.width)
        t0 = time.perf_counter()
        res = tr.update(inp, frame=t)
        dt += time.perf_counter() - t0
        if len(res):
            out[t] = Detections(res.height, res.width, res.classes, res.scores, res.ids, rles=res.get_rles())
    if offline:
        t0 = time.perf_counter()
        out = stitch(out, cfg, dets.num_frames)
        dt += time.perf_counter() - t0
    return out, 1e3 * dt / max(dets.num_frames, 1)


PEERS = {  # BoxMOT class, package defaults (embeddings / CMC off: no images), KITTI setting
    "ByteTrack": ("ByteTrack", dict(frame_rate=10), dict(min_hits=1, track_buffer=90, track_thresh=0.5)),
    "OC-SORT": ("OcSort", dict(), dict(min_hits=1, max_age=90, det_thresh=0.5)),
    "DeepOCSORT": ("DeepOcSort", dict(use_embeddings=False, cmc_off=True),
                   dict(min_hits=1, max_age=90, det_thresh=0.5)),
    "BoT-SORT": ("BotSort", dict(use_embeddings=False, use_cmc=False, frame_rate=10),
                 dict(min_hits=1, track_buffer=90, track_high_thresh=0.5)),
    "BoostTrack": ("BoostTrack", dict(use_embeddings=False, use_cmc=False),
                   dict(min_hits=1, max_age=90, det_thresh=0.5, aspect_ratio_thresh=1e9)),
    "HybridSORT": ("HybridSort", dict(use_embeddings=False, cmc_method=None),
                   dict(min_hits=1, max_age=90, det_thresh=0.5)),
}


def peer_factory(name: str, setting: str):
    import boxmot

    cls, defaults, kitti = PEERS[name]
    kw = dict(defaults, **(kitti if setting == "kitti" else {}))
    return lambda: getattr(boxmot, cls)(**kw)


def run_peer(make, dets: Sequence, cls: int):
    """A BoxMOT tracker on the masks' tight boxes; each output row keeps the mask of the input
    detection its last column names; overlaps resolved by score, as motskit's output."""
    tr = make()
    img = np.zeros((dets.height, dets.width, 3), np.uint8)
    out, dt = {}, 0.0
    for t in range(dets.num_frames):
        d = dets.frames.get(t)
        n = 0 if d is None else len(d)
        arr = np.zeros((n, 6), np.float32)
        if n:
            arr[:, :4] = mk.rle_boxes(d.rles)
            arr[:, 4] = d.scores
        t0 = time.perf_counter()
        o = np.asarray(tr.update(arr, img))
        dt += time.perf_counter() - t0
        if n == 0 or o.size == 0:
            continue
        o = o.reshape(-1, o.shape[-1])
        det_ind = o[:, -1].astype(np.int64)
        ids = o[:, 4].astype(np.int64)
        ok = (det_ind >= 0) & (det_ind < n)
        _, first = np.unique(det_ind[ok], return_index=True)
        rows = np.flatnonzero(ok)[first]
        if not len(rows):
            continue
        k = det_ind[rows]
        res = disjoint(Detections(d.height, d.width, np.full(len(k), cls), d.scores[k], cls * 100000 + ids[rows] + 1,
                                  rles=[d.rles[i] for i in k]))
        if len(res):
            out[t] = res
    return out, 1e3 * dt / max(dets.num_frames, 1)


def oracle(dets: Sequence, clean: bool):
    out = {}
    for t, d in dets.frames.items():
        ids = d.ids.copy()
        fp = ids < 0
        if clean:
            d = d.select(~fp)
            ids = ids[~fp]
        else:
            ids[fp] = 10 ** 7 + (-ids[fp])  # each false positive its own id
        if not len(d):
            continue
        o = disjoint(Detections(d.height, d.width, d.classes, d.scores, ids, rles=d.get_rles()))
        if len(o):
            out[t] = o
    return out, float("nan")


def online_oracle(dets: Sequence, k: int):
    """The true ids (each false positive its own id), each id reported from its k-th
    detection on: perfect association with an online persistence filter (what min_hits k
    does), the best an online tracker that tells false positives only by persistence can
    reach; k = 1 is `oracle`."""
    out, hits = {}, {}
    for t in sorted(dets.frames):
        d = dets.frames[t]
        ids = d.ids.copy()
        ids[ids < 0] = 10 ** 7 + (-ids[ids < 0])
        keep = np.zeros(len(d), bool)
        for j, i in enumerate(ids.tolist()):
            hits[i] = hits.get(i, 0) + 1
            keep[j] = hits[i] >= k
        if not keep.any():
            continue
        d = d.select(keep)
        o = disjoint(Detections(d.height, d.width, d.classes, d.scores, ids[keep], rles=d.get_rles()))
        if len(o):
            out[t] = o
    return out, float("nan")


def score(gt: dict[str, Sequence], res: dict[str, dict], cls_name: str) -> dict:
    from motskit.eval import evaluate

    seqs = {s: Sequence(s, gt[s].height, gt[s].width, res[s], gt[s].num_frames) for s in gt}
    c = evaluate(gt, seqs, classes=(cls_name,), validate=False).combined[cls_name]
    return {m: float(c[m]) for m in METRICS}


def methods(peers: bool = False) -> dict:
    """{name: callable(dets Sequence, cls) -> (frames, ms per frame)}."""
    m = {"iou-baseline": lambda d, c: run_motskit(baseline_config(), d)}
    for n in ("pointtrack", "paper", "default"):
        m[n] = (lambda n: lambda d, c: run_motskit(load_tracker_config(n), d))(n)
    m["default+stitch"] = lambda d, c: run_motskit(load_tracker_config("default"), d, offline=True)
    if peers:
        for name in PEERS:
            for setting in ("defaults", "kitti"):
                m[f"{name}:{setting}"] = (lambda mk_: lambda d, c: run_peer(mk_, d, c))(peer_factory(name, setting))
    m["oracle"] = lambda d, c: oracle(d, clean=False)
    m["clean-oracle"] = lambda d, c: oracle(d, clean=True)
    for k in (2, 3, 4, 5, 6):  # reference rows, run only when named (--methods)
        m[f"online-oracle:{k}"] = (lambda k: lambda d, c: online_oracle(d, k))(k)
    return m


def evaluate_methods(gt, dets, cls_name, meths: dict) -> dict[str, dict]:
    cls = CLASSES[cls_name]
    rows = {}
    for name, fn in meths.items():
        res, ms = {}, []
        for s in gt:
            with contextlib.redirect_stdout(io.StringIO()):
                r, t = fn(dets[s], cls)
            res[s] = r
            ms.append((t, dets[s].num_frames))
        row = score(gt, res, cls_name)
        nf = sum(n for _, n in ms)
        row["ms_per_frame"] = float(sum(t * n for t, n in ms) / max(nf, 1))
        rows[name] = row
    return rows


# ---- dense timing ----------------------------------------------------------------------------


class TrackHelperReference:
    """PointTrack's TrackHelper procedure as the spec (§4) describes it, written from the spec
    for timing and as an independent check of the `pointtrack` preset: each track holds its
    id, last mask (full frame) and last frame; every RLE of a frame is decoded to a full-frame
    mask; active tracks are those seen in the last keep_alive frames; sim = s (o - D) + w
    IoU(mask, last mask) (D = 0 without embeddings; IoU of the masks by pycocotools); a
    Hungarian assignment on -sim with pairs of sim <= t at cost 1e9, dropped afterwards; every
    unmatched detection starts a track at once. No motion, gate or class gate."""

    def __init__(self, s: float, o: float, w: float, t: float, keep_alive: int = 30):
        self.s, self.o, self.w, self.t, self.keep_alive = s, o, w, t, keep_alive
        self.masks: list[np.ndarray] = []  # full-frame last mask of each track (Fortran, uint8)
        self.rles: list[dict] = []
        self.last: list[int] = []
        self.ids: list[int] = []

    def update(self, rles: list[dict], t: int) -> np.ndarray:
        """Ids of the frame's detections (given as compressed RLEs)."""
        from scipy.optimize import linear_sum_assignment

        n = len(rles)
        full = mask_utils.decode(rles) if n else None  # (h, w, n): the full-frame masks
        ids = np.full(n, -1, np.int64)
        act = [j for j in range(len(self.ids)) if self.last[j] >= t - self.keep_alive]
        if n and act:
            iou = np.asarray(mask_utils.iou(rles, [self.rles[j] for j in act], [0] * len(act)), np.float64)
            sim = self.s * self.o + self.w * iou.reshape(n, len(act))
            cost = np.where(sim > self.t, -sim, 1e9)
            r, c = linear_sum_assignment(cost)
            for i, k in zip(r, c):
                if cost[i, k] < 1e9:
                    j = act[k]
                    ids[i] = self.ids[j]
                    self.masks[j], self.rles[j], self.last[j] = full[:, :, i], rles[i], t
        for i in np.flatnonzero(ids < 0):
            self.ids.append(len(self.ids) + 1)
            self.masks.append(full[:, :, i])
            self.rles.append(rles[i])
            self.last.append(t)
            ids[i] = self.ids[-1]
        return ids



def dense_frames(root: Path, names=("0011", "0012", "0014", "0015"), start=100, frames=60) -> list[Detections]:
    """~30 real car masks per frame: frames of several car sequences overlaid, made disjoint."""
    seqs = [kitti_mots.read_txt(root / "car" / f"{n}.txt", validate=False) for n in names]
    h, w = seqs[0].height, seqs[0].width
    out = []
    for t in range(start, start + frames):
        rles = [r for s in seqs if s.frames.get(t) is not None for r in s.frames[t].rles]
        d = Detections(h, w, np.ones(len(rles)), np.linspace(1.0, 0.5, len(rles)), np.full(len(rles), -1),
                       rles=rles).disjoint()
        out.append(Detections(h, w, d.classes, d.scores, d.ids, rles=d.get_rles()))
    return out


def dense_timing(root: Path, peers: bool, repeats: int = 5) -> dict:
    """ms per frame over the dense frames, interleaved: motskit's default from RLEs (whole
    update), from decoded bitmaps (its parts), and each peer's update on the boxes. Totals:
    the min over the rounds; parts: the min over the rounds of each round's median frame (the
    same statistic: this shared machine's speed drifts by up to 1.7x between rounds)."""
    fr = dense_frames(root)
    dec = []
    for d in fr:
        b = Detections(d.height, d.width, d.classes, d.scores, d.ids, rles=d.rles, bitmaps=d.get_bitmaps())
        dec.append(b)
    cfg = load_tracker_config("default")
    parts = {"features": [], "associate": [], "output": []}  # per round: the per-frame times

    def motskit_rle():
        tr = Tracker(cfg)
        for k, d in enumerate(fr):
            tr.update(Detections(d.height, d.width, d.classes, d.scores, d.ids, rles=d.rles), frame=k)

    def motskit_bitmaps():
        tr = Tracker(cfg)
        for p in parts:
            parts[p].append([])
        for k, d in enumerate(dec):
            tr.update(d, frame=k)
            for p in parts:
                parts[p][-1].append(tr.last_timing[p])

    pt = load_tracker_config("pointtrack").car

    def trackhelper_rle():
        ref = TrackHelperReference(pt.emb_scale, pt.emb_offset, pt.iou_weight, pt.threshold)
        for k, d in enumerate(fr):
            ref.update(d.rles, k)

    fns = {"default (RLE in)": motskit_rle, "default (bitmaps in)": motskit_bitmaps,
           "TrackHelper reference (RLE in)": trackhelper_rle}
    if peers:
        boxes = [np.concatenate([mk.rle_boxes(d.rles), d.scores[:, None], np.zeros((len(d), 1))], 1).astype(np.float32)
                 for d in fr]
        img = np.zeros((fr[0].height, fr[0].width, 3), np.uint8)
        for name in PEERS:
            for setting in ("kitti", "defaults"):
                make = peer_factory(name, setting)

                def run(make=make):
                    tr = make()
                    for b in boxes:
                        tr.update(b, img)
                fns[f"{name}:{setting}"] = run
    t = H.interleaved(fns, repeats=repeats, warmup=1)
    n = len(fr)
    summ = t.summary()
    ms = {k: v["wall_ms"]["min"] / n for k, v in summ.items()}
    cpu = {k: v["cpu_ms"]["min"] / n for k, v in summ.items()}
    # the same split of the bitmaps run in process CPU time (the shared cores' other processes
    # inflate wall time; CPU time much less): the tracker's clock swapped for this run only
    import motskit.tracking.tracker as trk

    class _CpuClock:
        perf_counter = staticmethod(time.process_time)

    cpu_parts = {p: [] for p in parts}
    clock, trk.time = trk.time, _CpuClock
    try:
        for _ in range(repeats):
            tr = Tracker(cfg)
            for p in parts:
                cpu_parts[p].append([])
            for k, d in enumerate(dec):
                tr.update(d, frame=k)
                for p in parts:
                    cpu_parts[p][-1].append(tr.last_timing[p])
    finally:
        trk.time = clock

    def best_median(rounds):
        return 1e3 * min(float(np.median(r)) for r in rounds if r)

    out = {"objects_per_frame": float(np.mean([len(d) for d in fr])), "frames": n, "ms_per_frame": ms,
           "cpu_ms_per_frame": cpu,
           "default_parts_cpu_ms_median": {p: best_median(v) for p, v in cpu_parts.items()},
           "trackhelper_over_default_rle": ms["TrackHelper reference (RLE in)"] / ms["default (RLE in)"],
           "trackhelper_over_default_rle_cpu": cpu["TrackHelper reference (RLE in)"] / cpu["default (RLE in)"],
           "default_parts_ms_median": {p: best_median(v[1:]) for p, v in parts.items()},  # v[0]: the warm-up
           "parts_statistic": "min over rounds of the round's median frame",
           "repeats": repeats,
           "load": t.as_dict()["load_before"],
           "thread_env": {v: os.environ.get(v) for v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}}
    return out


# ---- main ------------------------------------------------------------------------------------


def aggregate(rows: list[dict]) -> list[dict]:
    """Mean and sd over seeds per (profile, split, class, method); HOTA / AssA also as a
    fraction of the same seed's clean oracle."""
    keys = list(dict.fromkeys((r["profile"], r["split"], r["class"], r["method"]) for r in rows))
    out = []
    for k in keys:
        rs = [r for r in rows if (r["profile"], r["split"], r["class"], r["method"]) == k]
        agg = dict(zip(("profile", "split", "class", "method"), k), seeds=[r["seed"] for r in rs])
        for m in METRICS + ("HOTA_frac", "AssA_frac", "ms_per_frame"):
            v = np.array([r[m] for r in rs], dtype=np.float64)
            agg[m] = float(v.mean())
            agg[m + "_sd"] = float(v.std(ddof=1)) if len(v) > 1 else 0.0
        out.append(agg)
    return out


def run(a) -> tuple[list[dict], list[dict]]:
    root = Path(a.root)
    if not root.is_dir():
        raise SystemExit(f"{root}: real data not found")
    if a.peers:
        sys.path.insert(0, a.peers)
        logging.getLogger("boxmot").setLevel(logging.ERROR)
    meths = methods(peers=bool(a.peers))
    if a.methods:
        meths = {k: v for k, v in meths.items() if k in set(a.methods) | {"clean-oracle"}}
    else:
        meths = {k: v for k, v in meths.items() if not k.startswith("online-oracle")}
    rows = []
    gts = {c: load_class(root, c, split_names(root, c, a.split), a.max_frames, a.link_jump) for c in a.classes}
    partial = H.RESULTS / f"{Path(a.out).name}.partial.jsonl"
    partial.unlink(missing_ok=True)
    for seed in a.seeds:  # seed-major: a run cut short still has every profile for the first seeds
        for prof in a.profiles:
            for cls_name in a.classes:
                gt = gts[cls_name]
                t0 = time.perf_counter()
                dets = make_dets(gt, cls_name, prof, seed)
                res = evaluate_methods(gt, dets, cls_name, meths)
                clean = res["clean-oracle"]
                for name, r in res.items():
                    r.update(profile=prof, split=a.split, seed=seed, method=name, **{"class": cls_name})
                    r["HOTA_frac"] = r["HOTA"] / clean["HOTA"] if clean["HOTA"] else float("nan")
                    r["AssA_frac"] = r["AssA"] / clean["AssA"] if clean["AssA"] else float("nan")
                    rows.append(r)
                    with open(partial, "a") as f:
                        f.write(json.dumps(r, default=float) + "\n")
                print(f"{cls_name} {prof} seed {seed}: " + ", ".join(
                    f"{n} {100 * r['HOTA']:.1f}" for n, r in res.items()) + f"  ({time.perf_counter() - t0:.0f} s)",
                    flush=True)
    partial.unlink()  # complete: the result file has everything
    return rows, aggregate(rows)


def print_tables(agg: list[dict]) -> None:
    for (prof, split, cls_name) in dict.fromkeys((r["profile"], r["split"], r["class"]) for r in agg):
        rs = [r for r in agg if (r["profile"], r["split"], r["class"]) == (prof, split, cls_name)]
        print(f"\n{cls_name}, profile {prof}, {split} sequences, seeds {rs[0]['seeds']} (mean ± sd)")
        print(H.table(["method", "HOTA", "AssA", "IDS", "HOTA / clean oracle", "AssA / clean oracle", "ms/frame"],
                      [[r["method"], f"{100 * r['HOTA']:.1f} ± {100 * r['HOTA_sd']:.1f}",
                        f"{100 * r['AssA']:.1f} ± {100 * r['AssA_sd']:.1f}", f"{r['IDS']:.0f} ± {r['IDS_sd']:.0f}",
                        f"{100 * r['HOTA_frac']:.1f}%", f"{100 * r['AssA_frac']:.1f}%",
                        "-" if not np.isfinite(r["ms_per_frame"]) else f"{r['ms_per_frame']:.2f}"] for r in rs]))


def parser():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--root", default=str(DEFAULT_ROOT))
    p.add_argument("--quick", action="store_true", help="first 150 frames of each sequence")
    p.add_argument("--max-frames", type=int, default=None)
    p.add_argument("--split", choices=("report", "tune"), default="report")
    p.add_argument("--classes", nargs="+", default=["car", "pedestrian"])
    p.add_argument("--profiles", nargs="+", default=list(PROFILES), choices=list(ALL_PROFILES))
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    p.add_argument("--methods", nargs="+", default=None, help="subset of methods (clean-oracle always runs)")
    p.add_argument("--peers", default=None, help="folder with BoxMOT installed apart (pip --target)")
    p.add_argument("--timing", action="store_true", help="also the dense timing run (~30 car masks per frame)")
    p.add_argument("--timing-only", action="store_true", help="only the dense timing run")
    p.add_argument("--out", default="association", help="benchmarks/results/<OUT>.json")
    p.add_argument("--link-jump", type=float, default=LINK_JUMP,
                   help="pseudo-GT link distance at a 1-frame gap, in sizes (sqrt area)")
    p.add_argument("--link-stats", action="store_true",
                   help="only the pseudo-GT's treatment of adjacent-frame links per class and split (no tracker)")
    return p


def main(argv=None) -> int:
    a = parser().parse_args(argv)
    if a.quick and a.max_frames is None:
        a.max_frames = 150
    import torch

    torch.set_num_threads(1)
    record = H.record(a, seed=a.seeds[0])
    if a.link_stats:
        rows = [link_stats(Path(a.root), c, sp, a.max_frames, a.link_jump) for c in a.classes for sp in ("tune", "report")]
        print(H.table(list(rows[0]), [list(r.values()) for r in rows]))
        print(f"wrote {H.write_result(a.out, rows, record)}")
        return 0
    rows, agg = ([], []) if a.timing_only else run(a)
    print_tables(agg)
    if a.timing_only and a.peers:
        sys.path.insert(0, a.peers)
        logging.getLogger("boxmot").setLevel(logging.ERROR)
    extra = {"aggregate": agg, "profiles": {k: dataclasses.asdict(ALL_PROFILES[k]) for k in a.profiles},
             "tune_sequences": TUNE, "tune_profiles": TUNE_PROFILES,
             "configs": {n: cfgmod.to_dict(load_tracker_config(n)) for n in ("pointtrack", "paper", "default")}}
    if a.timing or a.timing_only:
        extra["dense_timing"] = dt = dense_timing(Path(a.root), bool(a.peers))
        print(f"\ndense timing ({dt['objects_per_frame']:.1f} car masks/frame, {dt['frames']} frames, min of "
              f"interleaved runs): " + ", ".join(f"{k} {v:.2f} ms" for k, v in dt["ms_per_frame"].items()))
        print("default from bitmaps, median ms per part: " +
              ", ".join(f"{k} {v:.3f}" for k, v in dt["default_parts_ms_median"].items()) + "; CPU time: " +
              ", ".join(f"{k} {v:.3f}" for k, v in dt["default_parts_cpu_ms_median"].items()))
        print("CPU ms per frame: " + ", ".join(f"{k} {v:.2f}" for k, v in dt["cpu_ms_per_frame"].items()))
    path = H.write_result(a.out, rows, record, extra=extra)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
