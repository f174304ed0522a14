"""Association benchmark on real trajectories (PointTrack's KITTI MOTS test-set output).

Pseudo ground truth: PointTrack's masks with its ids split into clean tracklets wherever
the id jumps (the files reuse ids for other objects, across gaps and even between
consecutive frames): a link survives only if the gap is <= 10 frames and the centre of mass
lies within 1 x gap x sqrt(area) of the tracklet's constant-velocity prediction (2x for a
tracklet's second mask) or within 0.5 x gap x sqrt(area) of its last centre (a noisy last
velocity must not cut an object that barely moved). Detections: the pseudo-GT damaged as a detector
would -- missed masks, occlusion gaps of several frames, a few pixels of jitter (masks
shifted), false positives (real masks from other frames, moved, living 1-3 frames) with
overlapping score ranges -- ids stripped. Each tracker re-tracks the detections (geometry
only: no images) and is scored against the pseudo-GT with motskit.eval (TrackEval when
motskit.eval is not importable). The oracle outputs the same detections with the true ids.
`default` is the streaming tracker, frame by frame (what a robot gets); `default+stitch` is
the same preset as `motskit associate` runs it on files: tracked, then stitched offline
(motskit.tracking.stitch), which may use later frames.

Sequences are split: `default` was tuned on the TUNE sequences only; the tables report the
others (REPORT). Timings: tracker.update per frame with masks already decoded (decoding
reported separately), split into `feat ms` (mask crops, areas, centres of mass: touches every
mask pixel), `assoc ms` (prediction, gate, mask IoU, Hungarian, track update, births) and
`out ms` (the reported masks made disjoint), and `stitch ms` (the offline pass, per frame of
the sequence, masks decoded again); a dense run overlays four car sequences for ~30 masks
per frame (`--timing-only` runs just that).

    python benchmarks/association.py [--quick] [--split report|tune|all] [--timing-only] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from motskit.data import kitti_mots
from motskit.data import masks as mk
from motskit.data.containers import Detections, Sequence
from motskit.tracking import Tracker, TrackerConfig, load_tracker_config
from motskit.tracking.config import ClassParams
from motskit.tracking.stitch import stitch

REPO = Path(__file__).resolve().parents[1]
DEFAULT_ROOT = REPO.parent / "shared" / "data" / "real" / "pointtrack_kitti_mots_test"
CLASSES = {"car": 1, "pedestrian": 2}
TUNE = {"car": ["0000", "0001", "0002", "0003", "0004", "0005"],
        "pedestrian": ["0000", "0002", "0003", "0004"]}
METRICS = ("HOTA", "AssA", "DetA", "sMOTSA", "IDS", "IDF1")


def baseline_config() -> TrackerConfig:
    """IoU-only Hungarian: last-mask IoU >= 0.3, immediate birth, keep-alive 30, no gate."""
    p = dict(emb_scale=0.0, emb_offset=0.0, iou_weight=1.0, threshold=0.0, min_iou=0.3, keep_alive=30)
    return TrackerConfig(car=ClassParams(**p), pedestrian=ClassParams(**p))


# ---- data ----------------------------------------------------------------------------


def pseudo_gt(seq: Sequence, cls: int, link_gap: int = 10, link_jump: float = 1.0,
              first_jump: float = 2.0, still_jump: float = 0.5) -> Sequence:
    """Split PointTrack's ids into clean tracklets with fresh ids (cls*1000 + k, or beyond).

    The files reuse ids, across gaps and even between consecutive frames, for other objects.
    Two successive appearances of one id (gap g frames) stay one tracklet only if
    g <= link_gap and the centre of mass lies within link_jump * g * sqrt(area) of where the
    tracklet's last step velocity puts it, or within still_jump * g * sqrt(area) of the last
    centre (first_jump * g * sqrt(area) of the last centre when the tracklet has only one
    mask so far). sqrt(area) is the new mask's.
    """
    last: dict[int, tuple] = {}
    k = 0
    frames = {}
    for t in sorted(seq.frames):
        d = seq.frames[t]
        cen = mk.mask_centres(mk.decode(d.rles, (d.height, d.width))).astype(np.float64)
        area = mk.rle_area(d.rles)
        ids = np.zeros(len(d), dtype=np.int64)
        for j, oid in enumerate(d.ids):
            oid = int(oid)
            prev = last.get(oid)
            link, vel = False, None
            if prev is not None:
                pt, pc, pa, pid, pv = prev
                g = t - pt
                size = np.sqrt(max(pa, 1))
                still = np.linalg.norm(cen[j] - pc)
                if pv is None:
                    link = g <= link_gap and still <= first_jump * g * size
                else:
                    link = g <= link_gap and (np.linalg.norm(cen[j] - pc - pv * g) <= link_jump * g * size
                                              or still <= still_jump * g * size)
                vel = (cen[j] - pc) / g
            if link:
                ids[j] = prev[3]
            else:
                k += 1
                ids[j] = cls * 1000 + k if k < 1000 else cls * 100000 + k
                vel = None
            last[oid] = (t, cen[j], area[j], ids[j], vel)
        frames[t] = Detections(d.height, d.width, d.classes, d.scores, ids, rles=list(d.rles))
    return Sequence(seq.name, seq.height, seq.width, frames, seq.num_frames)


def _shift(bm: np.ndarray, dx: int, dy: int) -> np.ndarray:
    out = np.zeros_like(bm)
    h, w = bm.shape
    ys, yd = (slice(0, h - dy), slice(dy, h)) if dy >= 0 else (slice(-dy, h), slice(0, h + dy))
    xs, xd = (slice(0, w - dx), slice(dx, w)) if dx >= 0 else (slice(-dx, w), slice(0, w + dx))
    out[yd, xd] = bm[ys, xs]
    return out


def damage(gt: Sequence, cls: int, rng: np.random.Generator, a) -> Sequence:
    """Detections with true ids kept in .ids (FPs: -1 - k); the caller strips them."""
    # occlusion gaps: per tracklet, with prob gap_prob, drop a run of gap_min..gap_max frames
    occ: dict[int, list[int]] = {}
    for t in sorted(gt.frames):
        for oid in gt.frames[t].ids:
            occ.setdefault(int(oid), []).append(t)
    drop = set()
    for oid in sorted(occ):
        fr = occ[oid]
        if len(fr) >= a.gap_max + 4 and rng.random() < a.gap_prob:
            L = int(rng.integers(a.gap_min, a.gap_max + 1))
            s = int(rng.integers(2, len(fr) - L - 1))
            drop.update((oid, t) for t in fr[s:s + L])
    pool = [(t, k) for t in sorted(gt.frames) for k in range(len(gt.frames[t]))]
    frames: dict[int, Detections] = {}
    fp_live: list[list] = []  # [bitmap, frames_left, score]
    nfp = 0
    h, w = gt.height, gt.width
    for t in range(gt.num_frames):
        d = gt.frames.get(t)
        bms, ids, scores = [], [], []
        if d is not None and len(d):
            full = mk.decode(d.rles, (h, w))
            for k in range(len(d)):
                oid = int(d.ids[k])
                if (oid, t) in drop or rng.random() < a.miss:
                    continue
                dx, dy = np.clip(np.round(rng.normal(0, a.jitter, 2)), -3, 3).astype(int)
                bms.append(_shift(full[k], int(dx), int(dy)))
                ids.append(oid)
                scores.append(rng.uniform(0.5, 1.0))
        n_true = 0 if d is None else len(d)
        for _ in range(int(rng.poisson(a.fp_rate * max(n_true, 1)))):
            tt, kk = pool[int(rng.integers(len(pool)))]
            src = mk.decode([gt.frames[tt].rles[kk]], (h, w))[0]
            dx, dy = int(rng.integers(-150, 151)), int(rng.integers(-40, 41))
            fp_live.append([_shift(src, dx, dy), int(rng.integers(1, 4)), rng.uniform(0.2, 0.8), nfp])
            nfp += 1
        for f in fp_live:
            jx, jy = np.clip(np.round(rng.normal(0, a.jitter, 2)), -3, 3).astype(int)
            bms.append(_shift(f[0], int(jx), int(jy)))
            ids.append(-1 - f[3])
            scores.append(f[2])
            f[1] -= 1
        fp_live = [f for f in fp_live if f[1] > 0]
        keep = [i for i, b in enumerate(bms) if b.any()]
        if keep:
            bm = np.stack([bms[i] for i in keep])
            frames[t] = Detections(h, w, np.full(len(keep), cls), np.array(scores)[keep],
                                   np.array(ids)[keep], rles=mk.encode(bm))
    return Sequence(gt.name, h, w, frames, gt.num_frames)


# ---- tracking ------------------------------------------------------------------------


def run_tracker(cfg: TrackerConfig, dets: Sequence, offline: bool = False):
    """-> (frames with ids, (frames, 4) seconds of [features, associate, output, stitch] per
    frame); offline: the tracks are then stitched (the sequence's stitch time spread evenly)."""
    tr = Tracker(cfg)
    out, times = {}, []
    for t in range(dets.num_frames):
        d = dets.frames.get(t)
        if d is None:
            d = Detections.empty(dets.height, dets.width)
        inp = Detections(d.height, d.width, d.classes, d.scores, np.full(len(d), -1), rles=d.rles)
        inp.get_bitmaps()  # decode (RLE -> bitmaps, boxes) outside the timed region
        inp.boxes
        res = tr.update(inp, frame=t)
        times.append((tr.last_timing["features"], tr.last_timing["associate"], tr.last_timing["output"]))
        if len(res):  # keep RLEs only: full-frame bitmaps of every frame would not fit in memory
            out[t] = Detections(res.height, res.width, res.classes, res.scores, res.ids, rles=res.get_rles())
    times = np.concatenate([np.array(times).reshape(-1, 3), np.zeros((len(times), 1))], axis=1)
    if offline:
        t0 = time.perf_counter()
        out = stitch(out, cfg, dets.num_frames)
        times[:, 3] = (time.perf_counter() - t0) / max(len(times), 1)
    return out, times


def oracle(dets: Sequence, cls: int):
    out = {}
    for t, d in dets.frames.items():
        ids = d.ids.copy()
        fp = ids < 0
        ids[fp] = 10 ** 7 + (-ids[fp])  # each FP its own id
        o = Detections(d.height, d.width, d.classes, d.scores, ids, rles=d.rles).disjoint()
        out[t] = Detections(o.height, o.width, o.classes, o.scores, o.ids, rles=o.get_rles())
    return out


# ---- scoring -------------------------------------------------------------------------


def score(gt: dict[str, Sequence], res: dict[str, dict], cls_name: str) -> dict:
    seqs = {s: Sequence(s, gt[s].height, gt[s].width, res[s], gt[s].num_frames) for s in gt}
    try:
        from motskit.eval import evaluate  # noqa: F401
    except ImportError:
        evaluate = None
    if evaluate is not None:
        rep = evaluate(gt, seqs, classes=(cls_name,))
        c = rep.combined[cls_name]
        return {m: float(c[m]) for m in METRICS}
    return _trackeval(gt, seqs, cls_name)


def _trackeval(gt, seqs, cls_name) -> dict:
    import trackeval

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for s in gt:
            kitti_mots.write_txt(tmp / "gt" / "label_02" / f"{s}.txt", gt[s].frames)
            kitti_mots.write_txt(tmp / "trk" / "x" / "data" / f"{s}.txt", seqs[s].frames)
        ds = trackeval.datasets.KittiMOTS({
            "GT_FOLDER": str(tmp / "gt"), "TRACKERS_FOLDER": str(tmp / "trk"), "OUTPUT_FOLDER": str(tmp / "o"),
            "TRACKERS_TO_EVAL": ["x"], "CLASSES_TO_EVAL": [cls_name], "PRINT_CONFIG": False,
            "SEQ_INFO": {s: gt[s].num_frames for s in gt}})
        ev = trackeval.Evaluator({"USE_PARALLEL": False, "PRINT_CONFIG": False, "PRINT_RESULTS": False,
                                  "TIME_PROGRESS": False, "PLOT_CURVES": False, "OUTPUT_SUMMARY": False,
                                  "OUTPUT_DETAILED": False, "LOG_ON_ERROR": None, "DISPLAY_LESS_PROGRESS": True,
                                  "PRINT_ONLY_COMBINED": True, "OUTPUT_EMPTY_CLASSES": False})
        import contextlib
        import io

        with contextlib.redirect_stdout(io.StringIO()):
            r, _ = ev.evaluate([ds], [trackeval.metrics.HOTA(), trackeval.metrics.CLEAR({"THRESHOLD": 0.5}),
                                      trackeval.metrics.Identity({"THRESHOLD": 0.5})])
        c = r["KittiMOTS"]["x"]["COMBINED_SEQ"][cls_name]
        return {"HOTA": float(np.mean(c["HOTA"]["HOTA"])), "AssA": float(np.mean(c["HOTA"]["AssA"])),
                "DetA": float(np.mean(c["HOTA"]["DetA"])), "sMOTSA": float(c["CLEAR"]["sMOTA"]),
                "IDS": float(c["CLEAR"]["IDSW"]), "IDF1": float(c["Identity"]["IDF1"])}


# ---- main ----------------------------------------------------------------------------


def load_class(root: Path, cls_name: str, names: list[str] | None, max_frames: int | None):
    cls = CLASSES[cls_name]
    out = {}
    for f in sorted((root / cls_name).glob("*.txt")):
        if names is not None and f.stem not in names:
            continue
        s = kitti_mots.read_txt(f, name=f.stem)
        if not s.frames:
            continue
        if max_frames is not None and s.num_frames > max_frames:
            s = Sequence(s.name, s.height, s.width, {t: d for t, d in s.frames.items() if t < max_frames},
                         max_frames)
            if not s.frames:
                continue
        out[f.stem] = pseudo_gt(s, cls)
    return out


OFFLINE = "default+stitch"  # the default preset as `motskit associate` runs it: tracked, then stitched


def methods(extra: dict | None = None, offline: bool = True) -> dict:
    """{name: (config, offline)}: the online trackers, then (offline) the stitched default."""
    m = {"iou-baseline": (baseline_config(), False)}
    for n in ("pointtrack", "paper", "default"):
        m[n] = (load_tracker_config(n), False)
    if offline:
        m[OFFLINE] = (load_tracker_config("default"), True)
    m.update(extra or {})
    return m


def run_class(cls_name, gt, dets, cfgs, with_oracle=True):
    cls = CLASSES[cls_name]
    rows = {}
    for name, cfg in cfgs.items():
        cfg, offline = cfg if isinstance(cfg, tuple) else (cfg, False)
        res, times = {}, []
        for s in gt:
            r, tm = run_tracker(cfg, dets[s], offline)
            res[s] = r
            times.append(tm)
        times = np.concatenate(times)
        row = score(gt, res, cls_name)
        row["feat ms"] = 1e3 * float(times[:, 0].mean())
        row["assoc ms"] = 1e3 * float(times[:, 1].mean())
        row["out ms"] = 1e3 * float(times[:, 2].mean())
        row["stitch ms"] = 1e3 * float(times[:, 3].mean())
        rows[name] = row
    if with_oracle:
        res = {s: oracle(dets[s], cls) for s in gt}
        row = score(gt, res, cls_name)
        row["feat ms"] = row["assoc ms"] = row["out ms"] = row["stitch ms"] = float("nan")
        rows["oracle"] = row
    return rows


def table(rows: dict, title: str) -> str:
    cols = list(METRICS) + ["feat ms", "assoc ms", "out ms", "stitch ms"]
    lines = [title, f"{'method':<16}" + "".join(f"{c:>10}" for c in cols)]
    for name, r in rows.items():
        cells = []
        for c in cols:
            v = r[c]
            if c == "IDS":
                cells.append(f"{int(v):>10d}")
            elif c.endswith("ms"):
                cells.append(f"{v:>10.3f}" if np.isfinite(v) else f"{'-':>10}")
            else:
                cells.append(f"{100 * v:>10.2f}")
        lines.append(f"{name:<16}" + "".join(cells))
    return "\n".join(lines)


def decode_ms(dets: dict[str, Sequence]) -> tuple[float, float]:
    """Mean ms/frame to decode the frames' RLEs to bitmaps and boxes."""
    n, dt = 0, 0.0
    for s in dets.values():
        for t in range(s.num_frames):
            d = s.frames.get(t)
            n += 1
            if d is not None and len(d):
                t0 = time.perf_counter()
                mk.decode(d.rles, (d.height, d.width))
                mk.rle_boxes(d.rles)
                dt += time.perf_counter() - t0
    return 1e3 * dt / max(n, 1)


def dense_timing(root: Path, names=("0011", "0012", "0014", "0015"), start=100, frames=80, repeats=5) -> dict:
    """ms/frame of tracker.update on ~30 real car masks per frame: frames t of several car
    sequences (same image size) overlaid and made disjoint, decoded beforehand; min over
    repeats per frame."""
    seqs = [kitti_mots.read_txt(root / "car" / f"{n}.txt", validate=False) for n in names]
    h, w = seqs[0].height, seqs[0].width
    fr = []
    for t in range(start, start + frames):
        rles, n = [], 0
        for s in seqs:
            d = s.frames.get(t)
            if d is not None:
                rles += d.rles
        d = Detections(h, w, np.ones(len(rles)), np.linspace(1.0, 0.5, len(rles)), np.full(len(rles), -1),
                       rles=rles).disjoint()  # overlaid sequences overlap; a segmenter's masks do not
        d = Detections(h, w, d.classes, d.scores, d.ids, rles=d.get_rles())
        d.get_bitmaps()
        d.boxes
        fr.append(d)
    out = {"objects_per_frame": float(np.mean([len(d) for d in fr])), "sequences": list(names),
           "frames": f"{start}-{start + frames - 1}", "features_ms": {}, "associate_ms": {}, "output_ms": {}}
    for name, (cfg, _) in methods(offline=False).items():
        best = np.full((len(fr), 3), np.inf)
        for _ in range(repeats):
            tr = Tracker(cfg)
            for k, d in enumerate(fr):
                tr.update(d, frame=k)
                lt = tr.last_timing
                best[k] = np.minimum(best[k], (lt["features"], lt["associate"], lt["output"]))
        out["features_ms"][name] = 1e3 * float(best[:, 0].mean())
        out["associate_ms"][name] = 1e3 * float(best[:, 1].mean())
        out["output_ms"][name] = 1e3 * float(best[:, 2].mean())
    return out


def parser():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--root", default=str(DEFAULT_ROOT))
    p.add_argument("--quick", action="store_true", help="first 150 frames of each sequence")
    p.add_argument("--max-frames", type=int, default=None)
    p.add_argument("--split", choices=("report", "tune", "all"), default="report")
    p.add_argument("--classes", nargs="+", default=["car", "pedestrian"])
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--miss", type=float, default=0.05, help="probability a mask is missed")
    p.add_argument("--gap-prob", type=float, default=0.3, help="probability a tracklet gets an occlusion gap")
    p.add_argument("--gap-min", type=int, default=3)
    p.add_argument("--gap-max", type=int, default=10)
    p.add_argument("--jitter", type=float, default=1.0, help="sigma of the mask shift in px (clipped to 3)")
    p.add_argument("--fp-rate", type=float, default=0.05, help="false positives per true mask per frame")
    p.add_argument("--timing-only", action="store_true", help="only the dense timing run (writes association_timing.json)")
    p.add_argument("--json", default=None, help="write results here (default: benchmarks/results/association.json)")
    return p


def prepare(a, cls_name):
    root = Path(a.root)
    if not root.is_dir():
        raise SystemExit(f"{root}: real data not found")
    names = None
    allnames = sorted(p.stem for p in (root / cls_name).glob("*.txt"))
    if a.split == "tune":
        names = TUNE[cls_name]
    elif a.split == "report":
        names = [n for n in allnames if n not in TUNE[cls_name]]
    max_frames = a.max_frames or (150 if a.quick else None)
    gt = load_class(root, cls_name, names, max_frames)
    rng = np.random.default_rng(a.seed + CLASSES[cls_name])
    dets = {s: damage(gt[s], CLASSES[cls_name], rng, a) for s in gt}
    return gt, dets


def main(argv=None) -> int:
    a = parser().parse_args(argv)
    import torch  # noqa: F401  (keep BLAS threads low on the shared machine)

    torch.set_num_threads(1)
    out = {"args": vars(a), "tune_sequences": TUNE, "classes": {}}
    for cls_name in [] if a.timing_only else a.classes:
        t0 = time.perf_counter()
        gt, dets = prepare(a, cls_name)
        nmask = sum(len(d) for s in gt.values() for d in s.frames.values())
        ndet = sum(len(d) for s in dets.values() for d in s.frames.values())
        nfr = sum(s.num_frames for s in gt.values())
        rows = run_class(cls_name, gt, dets, methods())
        dec = decode_ms(dets)
        o = rows["oracle"]
        dflt, base, off = rows["default"], rows["iou-baseline"], rows[OFFLINE]
        title = (f"{cls_name}: sequences {','.join(gt)} ({nfr} frames, {nmask} GT masks, {ndet} detections); "
                 f"RLE decode {dec:.3f} ms/frame (excluded)")
        print(table(rows, title))
        hr = dflt["HOTA"] / o["HOTA"] if o["HOTA"] else float("nan")
        ir = dflt["IDS"] / base["IDS"] if base["IDS"] else float("nan")
        hro = off["HOTA"] / o["HOTA"] if o["HOTA"] else float("nan")
        iro = off["IDS"] / base["IDS"] if base["IDS"] else float("nan")
        print(f"default (online)/oracle HOTA {100 * hr:.1f}%, IDS/baseline {ir:.3f};   "
              f"{OFFLINE}/oracle HOTA {100 * hro:.1f}%, IDS/baseline {iro:.3f}   "
              f"({time.perf_counter() - t0:.0f} s)\n")
        out["classes"][cls_name] = {"sequences": list(gt), "frames": nfr, "gt_masks": nmask, "detections": ndet,
                                    "decode_ms_per_frame": dec, "rows": rows,
                                    "default_over_oracle_hota": hr, "default_over_baseline_ids": ir,
                                    "offline_over_oracle_hota": hro, "offline_over_baseline_ids": iro}
        sys.stdout.flush()
    if "car" in a.classes or a.timing_only:
        dt = dense_timing(Path(a.root))
        out["dense_timing"] = dt
        print(f"dense timing: {dt['objects_per_frame']:.1f} real car masks/frame (car {'+'.join(dt['sequences'])} "
              f"overlaid, frames {dt['frames']}, decoded beforehand, min of 5 runs per frame), ms/frame:")
        print(f"{'method':<14}{'features':>10}{'associate':>10}{'output':>10}{'assoc+out':>10}")
        for k in dt["associate_ms"]:
            print(f"{k:<14}{dt['features_ms'][k]:>10.3f}{dt['associate_ms'][k]:>10.3f}{dt['output_ms'][k]:>10.3f}"
                  f"{dt['associate_ms'][k] + dt['output_ms'][k]:>10.3f}")
    default_json = "association_timing.json" if a.timing_only else "association.json"
    path = Path(a.json) if a.json else REPO / "benchmarks" / "results" / default_json
    out["load_average"] = os.getloadavg()
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=2, default=float))
    from motskit import config as cfgmod
    from motskit.runinfo import write_run_record

    write_run_record(path.parent, config={k: cfgmod.to_dict(v) for k, (v, _) in methods().items()}, seed=a.seed,
                     extra={"args": vars(a)}, name=path.stem + ".run.json")
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
