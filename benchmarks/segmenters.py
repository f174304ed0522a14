"""The seed paper's two systems on the same synthetic data: SOLOv2 + PointTrack embedder and
Spatial Embeddings (SE) + the same embedder, each tracked with the `paper` and `default`
trackers, laid out like the paper's Table 1 (sMOTSA, MOTSA, MOTSP, Recall, Precision, IDS
per class) and Table 2 (ms per stage, SE's clustering as its own row).

Both segmenters are trained here from scratch on the same `motskit synth` data with the same
wall-clock budget (`--budget-minutes`, each; cosine schedule over the budget), then run on
the held-out val sequences. The embedder is the bundled one (motskit/weights), the same for
both. Each segmenter's one operating point (SOLOv2's min_score; SE's seed threshold, which is
also its score floor) is chosen after training on the TRAINING sequences, by mask F1 at IoU >
0.5 over a fixed grid, the same rule for both; val is never used for choosing. SE's min_pixel
is fixed at 20 (objects of a 320x96 frame are far below PointTrack's 160-pixel minimum).
Table 2 gives ms per val frame: a stage's total time over all frames divided by the frame
count (point clouds and embedding run only on frames with detections); SE's segmentation row
is the pipeline's segmentation stage minus its clustering (network + conversion to masks), so
the two rows add up to what the pipeline measured. With a budget of minutes on a shared 2-core
CPU the numbers say little about the paper's systems (trained for days on KITTI): they show
both pipelines end to end, on equal terms, and what each stage costs here.

    nice -n 5 python benchmarks/segmenters.py --budget-minutes 18 --threads 1 [--work /tmp/motskit_segmenters]

`--reuse` skips the data and the training when --work holds both trained models (a tracker
change is then rerun on the same segmenters): the iterations and seconds come from each run's
metrics.csv, and the JSON records every checkpoint's SHA-256 either way.
"""

from __future__ import annotations

import argparse
import csv
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import torch

import _harness as H
from motskit.app.zoo import sha256
from motskit.data import kitti_mots as km
from motskit.eval import evaluate, load_for_eval
from motskit.models.pointtrack import load_embedder
from motskit.models.solov2.train import TrainSegConfig
from motskit.models.solov2.train import train as train_solov2
from motskit.models.solov2.transforms import AugmentConfig
from motskit.models.spatial_embeddings.train import SETrainConfig
from motskit.models.spatial_embeddings.train import train as train_se
from motskit.pipeline import MOTSPipeline, bundled_weights
from motskit.tracking import Tracker, load_tracker_config

METRICS = ("sMOTSA", "MOTSA", "MOTSP", "Recall", "Precision", "IDS")


class TimedSE:
    """The SE segmenter with its network and clustering timed apart (Table 2's rows)."""

    def __init__(self, seg):
        self.seg, self.times = seg, {"network": [], "clustering": []}
        self.classes, self.kind = seg.classes, seg.kind

    @property
    def device(self):
        return self.seg.device

    def predict(self, images_bgr, min_score: float = 0.0, disjoint: bool = True):
        from motskit.models.spatial_embeddings.segmenter import instances_to_detections

        t0 = time.perf_counter()
        raws = self.seg.raw(images_bgr)
        t1 = time.perf_counter()
        maps = [self.seg.cluster(r) for r in raws]
        t2 = time.perf_counter()
        self.times["network"].append(t1 - t0)
        self.times["clustering"].append(t2 - t1)
        return [instances_to_detections(m, self.seg.classes, min_score, disjoint) for m in maps]


SOLO_SCORES = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7)
SE_THRESHOLDS = (0.5, 0.6, 0.7, 0.8, 0.9)


def match_counts(det, gt) -> tuple[int, int, int]:
    """(matches, detections, GT objects) of one frame, cars and pedestrians; a match is a
    same-class pair with mask IoU > 0.5 (unique, since each side's masks are disjoint)."""
    det, gt = det.select(np.isin(det.classes, (1, 2))), gt.select(np.isin(gt.classes, (1, 2)))
    if len(det) and len(gt):
        d = det.get_bitmaps().reshape(len(det), -1).astype(np.float32)
        g = gt.get_bitmaps().reshape(len(gt), -1).astype(np.float32)
        inter = d @ g.T
        union = d.sum(1)[:, None] + g.sum(1)[None] - inter
        ok = (inter > 0.5 * union) & (det.classes[:, None] == gt.classes[None])
        return int(ok.sum()), len(det), len(gt)
    return 0, len(det), len(gt)


def choose(frames_by_setting: dict, gts: list) -> tuple[float, dict]:
    """The setting with the highest pooled mask F1 (ties: the strictest, i.e. the highest value)."""
    f1 = {}
    for k, dets in frames_by_setting.items():
        tp, nd, ng = map(sum, zip(*(match_counts(d, g) for d, g in zip(dets, gts))))
        f1[k] = 2 * tp / max(nd + ng, 1)
    return max(f1, key=lambda k: (f1[k], k)), f1


def select_operating_points(segmenters: dict, layout, seqs: list[str]) -> dict:
    """Per segmenter the chosen setting and the F1 of every grid point, on training frames."""
    images, gts = [], []
    for s in seqs:
        gt = layout.load_gt(s)
        for t in range(layout.num_frames(s)):
            images.append(layout.read_image(s, t))
            gts.append(gt.frame(t).disjoint())
    out = {}
    solo = segmenters["SOLOv2"]
    allsolo = [solo.predict([im], min_score=min(SOLO_SCORES))[0] for im in images]
    best, f1 = choose({v: [d.select(d.scores >= v).disjoint() for d in allsolo] for v in SOLO_SCORES}, gts)
    out["SOLOv2"] = {"parameter": "min_score", "chosen": best, "f1": f1}
    se = segmenters["SE"].seg
    from motskit.models.spatial_embeddings.segmenter import instances_to_detections

    raws = [se.raw([im])[0] for im in images]
    by = {}
    for v in SE_THRESHOLDS:
        se.config.threshold = v
        by[v] = [instances_to_detections(se.cluster(r), se.classes, 0.0, True) for r in raws]
    best, f1 = choose(by, gts)
    se.config.threshold = best
    out["SE"] = {"parameter": "threshold", "chosen": best, "f1": f1}
    return out


def train_both(args, work: Path, data: Path):
    """Synthetic data (once) and both segmenters trained with the same budget."""
    data = work / "synth"
    if not (data / "val.seqmap").is_file():
        subprocess.run([sys.executable, "-m", "motskit.cli.main", "synth", "--out", str(data), "--sequences",
                        str(args.sequences), "--frames", str(args.frames), "--size", args.size, "--seed",
                        str(args.seed), "--val-fraction", "0.25", "--overwrite"], check=True)
    w, h = (int(v) for v in args.size.split("x"))
    aug = AugmentConfig(short_sizes=(h,), max_long=w, hue=0.0)
    t0 = time.time()
    solo = train_solov2(TrainSegConfig(model_preset="tiny", model={"test_scale": [w, h]}, augment=aug, epochs=10000,
                                       batch_size=2, optimizer="adamw", lr=0.003, lr_schedule="cosine",
                                       schedule_clock="time", max_minutes=args.budget_minutes, warmup_iters=20,
                                       seed=args.seed, log_every=20, num_threads=args.threads),
                        data, work / "solov2", progress=False)
    t_solo = time.time() - t0
    t0 = time.time()
    se = train_se(SETrainConfig(model={"classes": ["car", "pedestrian"], "pad_to": None, "threshold": 0.9,
                                       "min_pixel": 20},
                                augment=aug, epochs=10000, batch_size=2, lr=5e-4, lr_schedule="cosine",
                                schedule_clock="time", max_minutes=args.budget_minutes, warmup_iters=20,
                                seed=args.seed, log_every=20, num_threads=args.threads),
                  data, work / "se", progress=False)
    t_se = time.time() - t0
    return solo, t_solo, se, t_se


def reused(run_dir: Path):
    """A finished training run in run_dir: its final model and, from metrics.csv, its
    iterations and seconds."""
    ckpt = run_dir / "model_final.pt"
    if not ckpt.is_file():
        raise SystemExit(f"--reuse: {ckpt} not found (train first, without --reuse)")
    with open(run_dir / "metrics.csv", newline="") as f:
        last = list(csv.DictReader(f))[-1]
    return {"checkpoint": ckpt, "iterations": int(last["iteration"])}, float(last["seconds"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--budget-minutes", type=float, default=18.0, help="training wall clock per segmenter")
    ap.add_argument("--work", default="/tmp/motskit_segmenters")
    ap.add_argument("--sequences", type=int, default=8)
    ap.add_argument("--frames", type=int, default=16)
    ap.add_argument("--size", default="320x96")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--select-sequences", type=int, default=3, help="training sequences the operating points are chosen on")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="segmenters")
    ap.add_argument("--reuse", action="store_true", help="use the models already trained in --work")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    run = H.record(args, seed=args.seed)
    work = Path(args.work)
    data = work / "synth"
    if args.reuse:
        solo, t_solo = reused(work / "solov2")
        se, t_se = reused(work / "se")
    else:
        solo, t_solo, se, t_se = train_both(args, work, data)
    from motskit.models import load_segmenter

    torch.set_num_threads(args.threads)
    segmenters = {"SOLOv2": load_segmenter(solo["checkpoint"]), "SE": TimedSE(load_segmenter(se["checkpoint"]))}
    layout = km.KittiMOTSLayout(data)
    val = list(km.read_seqmap(data / "val.seqmap"))
    train_seqs = list(km.read_seqmap(data / "train.seqmap"))[:args.select_sequences]
    chosen = select_operating_points(segmenters, layout, train_seqs)
    min_scores = {"SOLOv2": chosen["SOLOv2"]["chosen"], "SE": chosen["SE"]["chosen"]}
    print("operating points (training sequences " + ", ".join(train_seqs) + "):",
          {k: (v["chosen"], {g: round(f, 3) for g, f in v["f1"].items()}) for k, v in chosen.items()}, flush=True)
    rows, stages = [], {}
    for sname, seg in segmenters.items():
        for tname in ("paper", "default"):
            emb = load_embedder(bundled_weights("pointtrack"), "cpu")
            pipe = MOTSPipeline(seg, Tracker(load_tracker_config(tname)), emb, seed=args.seed,
                                min_score=min_scores[sname])
            out = work / "tracks" / f"{sname}_{tname}"
            out.mkdir(parents=True, exist_ok=True)
            n_frames, n_dets = 0, 0
            for s in val:
                pipe.reset()
                frames = {}
                for t in range(layout.num_frames(s)):
                    frames[t] = pipe.step(layout.read_image(s, t), frame=t)
                    n_frames += 1
                    n_dets += len(frames[t])
                km.write_txt(out / f"{s}.txt", frames)
            gt, res = load_for_eval(data, out, seqmap=data / "val.seqmap")
            rep = evaluate(gt, res)
            for cls in ("car", "pedestrian"):
                rows.append({"segmenter": sname, "tracker": tname, "class": cls,
                             **{m: rep.combined[cls][m] for m in METRICS}})
            tim = pipe.timer.summary()
            st = {k: v["mean_ms"] * v["n"] / n_frames for k, v in tim.items()}  # per val frame
            if isinstance(seg, TimedSE):  # split the pipeline's segmentation stage into network + clustering
                clus = 1000 * sum(seg.times["clustering"]) / n_frames
                st["network"] = 1000 * sum(seg.times["network"]) / n_frames
                st["segmentation"] -= clus
                st["clustering"] = clus
                seg.times = {"network": [], "clustering": []}
            stages[f"{sname} + {tname}"] = {**st, "frames": n_frames, "tracks_written": n_dets,
                                            "frames_with_detections": tim.get("point_clouds", {}).get("n", 0)}
    table1 = H.table(["metric"] + [f"{r['segmenter']} {r['tracker']} {r['class']}" for r in rows],
                     [[m] + [100 * r[m] if m != "IDS" else r[m] for r in rows] for m in METRICS])
    names = list(stages)
    order = ("segmentation", "clustering", "point_clouds", "embedding", "association")
    table2 = H.table(["stage (ms/frame)"] + names,
                     [[k] + [stages[n].get(k) for n in names] for k in order]
                     + [["overall"] + [sum(stages[n].get(k) or 0.0 for k in order) for n in names]])
    print(f"training budget {args.budget_minutes} min each: SOLOv2 {solo['iterations']} iterations "
          f"({t_solo:.0f} s), SE {se['iterations']} iterations ({t_se:.0f} s)")
    print("Table 1 layout (val, percent; IDS count)\n" + table1)
    print("Table 2 layout (ms per frame, CPU)\n" + table2)
    H.write_result(args.out, rows, run, extra={"stages_ms": stages, "val_sequences": val,
                                               "operating_points": {k: {**v, "f1": {str(g): f for g, f in v["f1"].items()}}
                                                                    for k, v in chosen.items()},
                                               "selection_sequences": train_seqs,
                                               "training": {"budget_minutes": args.budget_minutes,
                                                            "solov2_iterations": solo["iterations"],
                                                            "solov2_seconds": t_solo,
                                                            "se_iterations": se["iterations"],
                                                            "se_seconds": t_se, "reused": args.reuse,
                                                            "solov2_sha256": sha256(solo["checkpoint"]),
                                                            "se_sha256": sha256(se["checkpoint"])},
                                               "table1": table1, "table2": table2})


if __name__ == "__main__":
    main()
