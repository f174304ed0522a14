"""Random KITTI MOTS cases for metric tests and the evaluation benchmark.

GT: ellipses moving smoothly, painted far-to-near into one id map per frame, so masks are
disjoint by construction, plus small class-10 ignore regions. Tracker output: the same
objects redrawn with jittered centre/axes (still painted into one id map, so disjoint),
some missed, some id switches and swapped classes, and false positives, some of them
inside ignore regions. Deterministic for a seed. Loaded by path (tests/eval/conftest.py,
benchmarks/eval_speed.py), not a package module.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
from pycocotools import mask as mask_utils


def _encode_idmap(idmap: np.ndarray, values: np.ndarray) -> list[str]:
    """Compressed RLE counts of (idmap == v) for each v, from the id map's column-major runs
    (no per-value full-frame bitmaps; pycocotools compresses the run lists)."""
    if len(values) == 0:
        return []
    h, w = idmap.shape
    flat = idmap.T.reshape(-1)
    change = np.flatnonzero(flat[1:] != flat[:-1]) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change, [flat.size]])
    vals = flat[starts]
    out = []
    for v in values:
        sel = vals == v
        s, e = starts[sel], ends[sel]
        # alternating background/foreground runs, starting with background
        bounds = np.empty(2 * len(s) + 2, np.int64)
        bounds[0] = 0
        bounds[1:-1:2] = s
        bounds[2:-1:2] = e
        bounds[-1] = flat.size
        counts = np.diff(bounds).tolist()
        if counts[-1] == 0:  # mask reaches the last pixel: no trailing background run
            counts.pop()
        r = mask_utils.frPyObjects({"size": [h, w], "counts": counts}, h, w)
        out.append(r["counts"].decode("ascii"))
    return out


def _paint(h, w, objs):
    """objs: list of (value, cx, cy, ax, ay, angle, depth); nearer (larger depth) on top."""
    idmap = np.zeros((h, w), np.int32)
    for val, cx, cy, ax, ay, ang, _ in sorted(objs, key=lambda o: o[6]):
        cv2.ellipse(idmap, (int(round(cx)), int(round(cy))), (max(1, int(round(ax))), max(1, int(round(ay)))),
                    float(ang), 0, 360, int(val), -1)
    return idmap


def generate_sequence(rng: np.random.Generator, num_frames: int, h: int, w: int, n_objects: int = 6,
                      n_ignore: int = 1, jitter: float = 1.5, p_miss: float = 0.05, p_switch: float = 0.01,
                      p_class_swap: float = 0.01, fp_rate: float = 0.3, p_fp_in_ignore: float = 0.3,
                      density: float = 1.0):
    """Return (gt_lines, tracker_lines): lists of KITTI MOTS txt lines."""
    scale = min(h, w)
    tracks = []
    for k in range(n_objects):
        cls = 1 if rng.random() < 0.6 else 2
        start = int(rng.integers(0, max(1, num_frames // 2)))
        length = int(rng.integers(max(1, num_frames // 3), num_frames + 1))
        size = scale * rng.uniform(0.06, 0.22) * density
        ax, ay = (size * 1.6, size * 0.8) if cls == 1 else (size * 0.45, size * 1.2)
        tracks.append(dict(
            cls=cls, gid=cls * 1000 + k + 1, tid=100 + k, start=start, end=min(num_frames, start + length),
            x=rng.uniform(0, w), y=rng.uniform(0.3 * h, h), vx=rng.normal(0, w / 150), vy=rng.normal(0, h / 400),
            ax=ax, ay=ay, ang=rng.uniform(-15, 15), depth=rng.random(),
            gap=(int(rng.integers(0, num_frames)), int(rng.integers(1, 4))) if rng.random() < 0.3 else None,
        ))
    ignores = [dict(x=rng.uniform(0, w), y=rng.uniform(0, 0.4 * h), a=scale * rng.uniform(0.03, 0.08))
               for _ in range(n_ignore)]
    next_tid = 1000
    gt_lines, tr_lines = [], []
    for t in range(num_frames):
        gobjs, tobjs, info = [], [], {}
        for ig_k, ig in enumerate(ignores):
            gobjs.append((10000, ig["x"], ig["y"], ig["a"] * 1.5, ig["a"], 0.0, -1.0))
        for tr in tracks:
            if not (tr["start"] <= t < tr["end"]):
                continue
            if tr["gap"] and tr["gap"][0] <= t < tr["gap"][0] + tr["gap"][1]:
                continue
            dt = t - tr["start"]
            cx, cy = tr["x"] + tr["vx"] * dt, tr["y"] + tr["vy"] * dt
            if not (-tr["ax"] < cx < w + tr["ax"] and -tr["ay"] < cy < h + tr["ay"]):
                continue
            gobjs.append((tr["gid"], cx, cy, tr["ax"], tr["ay"], tr["ang"], tr["depth"]))
            if rng.random() < p_miss:
                continue
            if rng.random() < p_switch:
                tr["tid"] = next_tid
                next_tid += 1
            tcls = tr["cls"] if rng.random() >= p_class_swap else 3 - tr["cls"]
            val = tr["tid"]
            info[val] = tcls
            tobjs.append((val, cx + rng.normal(0, jitter), cy + rng.normal(0, jitter),
                          tr["ax"] * rng.uniform(0.9, 1.1), tr["ay"] * rng.uniform(0.9, 1.1), tr["ang"], tr["depth"]))
        n_fp = rng.poisson(fp_rate)
        for _ in range(n_fp):
            val = next_tid
            next_tid += 1
            info[val] = int(rng.integers(1, 3))
            if ignores and rng.random() < p_fp_in_ignore:
                ig = ignores[int(rng.integers(len(ignores)))]
                cx, cy, a = ig["x"] + rng.normal(0, 1), ig["y"] + rng.normal(0, 1), ig["a"] * 0.8
                tobjs.append((val, cx, cy, a, a * 0.7, 0.0, 2.0))
            else:
                a = scale * rng.uniform(0.03, 0.1)
                tobjs.append((val, rng.uniform(0, w), rng.uniform(0, h), a, a * 0.7, 0.0, rng.random()))
        gmap = _paint(h, w, gobjs)
        gvals = np.unique(gmap)
        gvals = gvals[gvals != 0]
        for v, c in zip(gvals, _encode_idmap(gmap, gvals)):
            cls = 10 if v == 10000 else v // 1000
            gt_lines.append(f"{t} {v} {cls} {h} {w} {c}")
        tmap = _paint(h, w, tobjs)
        tvals = np.unique(tmap)
        tvals = tvals[tvals != 0]
        for v, c in zip(tvals, _encode_idmap(tmap, tvals)):
            tr_lines.append(f"{t} {v} {info[int(v)]} {h} {w} {c}")
    return gt_lines, tr_lines


def write_case(root, seqs: dict[str, tuple[list[str], list[str]]]) -> tuple[Path, Path]:
    """Write {seq: (gt_lines, tracker_lines)} as root/gt/<seq>.txt and root/res/<seq>.txt."""
    root = Path(root)
    (root / "gt").mkdir(parents=True, exist_ok=True)
    (root / "res").mkdir(parents=True, exist_ok=True)
    for seq, (g, r) in seqs.items():
        (root / "gt" / f"{seq}.txt").write_text("".join(s + "\n" for s in g))
        (root / "res" / f"{seq}.txt").write_text("".join(s + "\n" for s in r))
    return root / "gt", root / "res"


def generate_grid_sequence(rng: np.random.Generator, num_frames: int, rows: int = 4, cols: int = 8,
                           block: int = 4, p_obj: float = 0.6):
    """Block-grid case full of exact ties: GT objects are horizontal pairs of blocks; the
    tracker outputs the pair, one block (IoU exactly 0.5), both blocks as two masks (two
    IoU-0.5 candidates, so matching needs the Hungarian solver), or nothing, plus FPs in
    empty slots and inside ignore slots; ids are noisy, classes sometimes swapped.
    Returns (gt_lines, tracker_lines, (h, w))."""
    h, w = rows * block, cols * block
    slots = [(r, c) for r in range(rows) for c in range(0, cols - 1, 2)]
    slot_cls = {s: int(rng.choice([1, 2, 10], p=[0.45, 0.45, 0.1])) for s in slots}
    gt_lines, tr_lines = [], []
    for t in range(num_frames):
        gmap = np.zeros((h, w), np.int32)
        tmap = np.zeros((h, w), np.int32)
        tcls = {}
        used = set()

        def new_id(pref):
            i = pref
            while i in used:
                i = int(rng.integers(1, 60))
            used.add(i)
            return i

        for k, (r, c) in enumerate(slots):
            y0, y1 = r * block, (r + 1) * block
            xa, xb, xc = c * block, (c + 1) * block, (c + 2) * block
            cls = slot_cls[(r, c)]
            present = rng.random() < p_obj
            if present:
                gid = 10000 if cls == 10 else cls * 1000 + k
                gmap[y0:y1, xa:xc] = gid
            u = rng.random()
            oc = cls if cls != 10 else int(rng.integers(1, 3))
            if rng.random() < 0.1:
                oc = 3 - oc
            pref = k + 1 if rng.random() < 0.85 else int(rng.integers(1, 60))
            if (present or cls == 10) and u < 0.45:
                i = new_id(pref); tmap[y0:y1, xa:xc] = i; tcls[i] = oc
            elif present and u < 0.6:
                i = new_id(pref); tmap[y0:y1, xa:xb] = i; tcls[i] = oc
            elif present and u < 0.75:
                i = new_id(pref); tmap[y0:y1, xa:xb] = i; tcls[i] = oc
                j = new_id(int(rng.integers(1, 60))); tmap[y0:y1, xb:xc] = j; tcls[j] = oc
            elif not present and u < 0.2:
                i = new_id(pref); tmap[y0:y1, xb:xc] = i; tcls[i] = oc
        for mp, out, is_gt in ((gmap, gt_lines, True), (tmap, tr_lines, False)):
            vals = np.unique(mp)
            vals = vals[vals != 0]
            for v, cnt in zip(vals, _encode_idmap(mp, vals)):
                cl = (10 if v == 10000 else v // 1000) if is_gt else tcls[int(v)]
                out.append(f"{t} {v} {cl} {h} {w} {cnt}")
    return gt_lines, tr_lines, (h, w)
