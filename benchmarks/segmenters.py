"""The seed paper's two systems on the same synthetic data: SOLOv2 + PointTrack embedder and
Spatial Embeddings (SE) + the same embedder, each tracked with the `paper` and `default`
trackers, laid out like the paper's Table 1 (sMOTSA, MOTSA, MOTSP, Recall, Precision, IDS
per class) and Table 2 (ms per stage, SE's clustering as its own row).

Both segmenters are trained here from scratch on the same `motskit synth` data with the same
wall-clock budget (`--budget-minutes`, each; cosine schedule over the budget), then run on
the held-out val sequences. The embedder is the bundled one (motskit/weights). Clustering
settings of the SE model are fixed beforehand (threshold 0.9, min_pixel 20: objects of a
320x96 frame are far below PointTrack's 160-pixel minimum), not tuned on val. With a budget
of minutes on a shared 2-core CPU the numbers say little about the paper's systems: they
show that both pipelines run end to end and what each stage costs here.

    python benchmarks/segmenters.py --budget-minutes 3 [--work /tmp/motskit_segmenters]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

import torch

import _harness as H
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--budget-minutes", type=float, default=3.0, help="training wall clock per segmenter")
    ap.add_argument("--work", default="/tmp/motskit_segmenters")
    ap.add_argument("--sequences", type=int, default=8)
    ap.add_argument("--frames", type=int, default=16)
    ap.add_argument("--size", default="320x96")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="segmenters")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    run = H.record(args, seed=args.seed)
    work = Path(args.work)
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
                                       seed=args.seed, log_every=20),
                        data, work / "solov2", progress=False)
    t_solo = time.time() - t0
    t0 = time.time()
    se = train_se(SETrainConfig(model={"classes": ["car", "pedestrian"], "pad_to": None, "threshold": 0.9,
                                       "min_pixel": 20},
                                augment=aug, epochs=10000, batch_size=2, lr=5e-4, lr_schedule="cosine",
                                schedule_clock="time", max_minutes=args.budget_minutes, warmup_iters=20,
                                seed=args.seed, log_every=20),
                  data, work / "se", progress=False)
    t_se = time.time() - t0
    from motskit.models import load_segmenter

    segmenters = {"SOLOv2": load_segmenter(solo["checkpoint"]), "SE": TimedSE(load_segmenter(se["checkpoint"]))}
    layout = km.KittiMOTSLayout(data)
    val = list(km.read_seqmap(data / "val.seqmap")) if hasattr(km, "read_seqmap") else None
    if val is None:
        val = [line.split()[0] for line in (data / "val.seqmap").read_text().splitlines() if line.strip()]
    rows, stages = [], {}
    for sname, seg in segmenters.items():
        for tname in ("paper", "default"):
            emb = load_embedder(bundled_weights("pointtrack"), "cpu")
            pipe = MOTSPipeline(seg, Tracker(load_tracker_config(tname)), emb, seed=args.seed, min_score=0.4)
            out = work / "tracks" / f"{sname}_{tname}"
            out.mkdir(parents=True, exist_ok=True)
            n_frames = 0
            for s in val:
                pipe.reset()
                frames = {}
                for t in range(layout.num_frames(s) if hasattr(layout, "num_frames") else args.frames):
                    frames[t] = pipe.step(layout.read_image(s, t), frame=t)
                    n_frames += 1
                km.write_txt(out / f"{s}.txt", frames)
            gt, res = load_for_eval(data, out, seqmap=data / "val.seqmap")
            rep = evaluate(gt, res)
            for cls in ("car", "pedestrian"):
                rows.append({"segmenter": sname, "tracker": tname, "class": cls,
                             **{m: rep.combined[cls][m] for m in METRICS}})
            tim = pipe.timer.summary()
            st = {k: v["mean_ms"] for k, v in tim.items()}
            if isinstance(seg, TimedSE):  # split the pipeline's segmentation stage into network + clustering
                st["segmentation"] = 1000 * sum(seg.times["network"]) / len(seg.times["network"])
                st["clustering"] = 1000 * sum(seg.times["clustering"]) / len(seg.times["clustering"])
                seg.times = {"network": [], "clustering": []}
            stages[f"{sname} + {tname}"] = {**st, "frames": n_frames}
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
                                               "training": {"budget_minutes": args.budget_minutes,
                                                            "solov2_iterations": solo["iterations"],
                                                            "se_iterations": se["iterations"]},
                                               "table1": table1, "table2": table2})


if __name__ == "__main__":
    main()
