"""Per-stage latency of the whole method, laid out like the seed paper's Table 2.

    .venv/bin/python benchmarks/pipeline_latency.py [--frames 20] [--device cpu]
        [--segmenter r34_light|CKPT] [--embedder bundled|CKPT] [--json benchmarks/results/pipeline_latency.json]

Frames: a synthetic 1242x375 KITTI-like sequence (dense traffic). Segmentation is timed on
the full frames with SOLOv2 (default: the paper's light R34 at random init -- the network
cost does not depend on the weights; post-processing does, so `--segmenter CKPT` times a
trained one). The tracking stages (point clouds, embedding network, association) run on the
sequence's ground-truth masks, so they see realistic object counts whatever the segmenter
finds. The numpy per-object point-cloud reference (PointTrack's way) is timed on the same
masks in the same run. The paper's column is its V100 figure; ratios are paper / motskit. Writes
the result with the run record of benchmarks/_harness.py (command, commit, load at the start and
the end, CPU); per stage the mean, standard deviation, median and minimum over the frames (the
stages run in sequence on each frame, as in the pipeline, so they are not interleaved A/B
timings; the numpy reference runs after the stages on every frame).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

import _harness as H
from motskit.data import kitti_mots as km
from motskit.data.classes import IGNORE
from motskit.data.synth import SynthConfig, generate
from motskit.models.pointtrack import load_embedder
from motskit.models.pointtrack.pointcloud_ref import point_clouds_ref
from motskit.models.solov2 import SOLOv2, load_segmenter, preset
from motskit.pipeline import StageTimer, bundled_weights, tracking_stages
from motskit.tracking import Tracker, load_tracker_config

PAPER_V100_MS = {"segmentation": (68, 20), "point_clouds": (11, 10), "embedding": (5, 3), "association": (8, 7)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--segmenter", default="r34_light", help="SOLOv2 preset (random init) or checkpoint")
    ap.add_argument("--embedder", default="bundled")
    ap.add_argument("--points", default="auto", help="'auto' (device default) or 'paper' (1000+500)")
    ap.add_argument("--threads", type=int, default=0, help="torch threads (0: leave as is)")
    ap.add_argument("--json", default="benchmarks/results/pipeline_latency.json")
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    dev = args.device
    run = H.record(args, seed=4242)

    with tempfile.TemporaryDirectory() as tmp:
        generate(tmp, SynthConfig(frames=args.frames, sequences=1, seed=4242, density=2.0), progress=False,
                 overwrite=True)
        layout = km.KittiMOTSLayout(tmp)
        images = [layout.read_image("0000", t) for t in range(args.frames)]
        gt = layout.load_gt("0000")

    if Path(args.segmenter).is_file():
        seg = load_segmenter(args.segmenter, device=dev)
    else:
        torch.manual_seed(0)
        seg = SOLOv2(preset(args.segmenter)).to(dev).eval()
    emb_path = bundled_weights("pointtrack") if args.embedder == "bundled" else Path(args.embedder)
    points = None if args.points == "paper" else "auto"
    embedder = load_embedder(emb_path, device=dev, points=points)
    tracker = Tracker(load_tracker_config("default"))
    timer = StageTimer(dev)
    ref_ms, n_obj = [], []
    with torch.inference_mode():
        # Warm-up: the first call of each stage pays one-time allocation and kernel selection.
        seg.predict([images[0]])
        d0 = gt.frame(0).select(gt.frame(0).classes != IGNORE)
        for _ in range(2):
            embedder.embed_clouds(embedder.point_clouds(images[0], d0))
        embedder.reset(0)
        for t, img in enumerate(images):
            t0 = timer.start()
            seg.predict([img])
            timer.stop("segmentation", t0)
            det = gt.frame(t)
            det = det.select(det.classes != IGNORE)
            n_obj.append(len(det))
            if len(det) == 0:
                continue
            # A segmenter hands over bitmaps: decode the GT RLEs outside every timer.
            bitmaps = det.get_bitmaps()
            tracking_stages(timer, timer.start(), embedder, tracker, img, det)
            r0 = time.perf_counter()
            point_clouds_ref(img, bitmaps, det.classes, embedder.points, rng=np.random.default_rng(t))
            ref_ms.append((time.perf_counter() - r0) * 1000)
    s = timer.summary()
    for k, v in timer.times.items():  # medians and minima next to the means (StageTimer keeps the samples)
        st = H.stats([1000.0 * t for t in v])
        s[k].update(median_ms=st["median"], min_ms=st["min"])
    ref = H.stats(ref_ms)
    rows = []
    print(f"per-frame latency, {args.frames} frames 1242x375, {np.mean(n_obj):.1f} objects/frame (max {max(n_obj)}), "
          f"device {dev}, points {embedder.points.n_fg}+{embedder.points.n_env}, torch threads {torch.get_num_threads()}")
    print(f"{'stage':<16}{'motskit mean ms':>18}{'median':>9}{'min':>9}{'paper V100 ms':>16}{'paper/motskit':>15}")
    tot = tot_med = 0.0
    for k, (p_mean, p_std) in PAPER_V100_MS.items():
        m, sd, med, mn = s[k]["mean_ms"], s[k]["std_ms"], s[k]["median_ms"], s[k]["min_ms"]
        tot += m
        tot_med += med
        rows.append({"stage": k, "mean_ms": m, "std_ms": sd, "median_ms": med, "min_ms": mn, "n": s[k]["n"],
                     "paper_ms": p_mean, "paper_std_ms": p_std})
        print(f"{k:<16}{m:>10.1f} ±{sd:>5.1f}{med:>9.1f}{mn:>9.1f}{p_mean:>10} ±{p_std:>3}{p_mean / m:>14.2f}x")
    print(f"{'overall':<16}{tot:>18.1f}{tot_med:>9.1f}{'':>9}{92:>16}{92 / tot:>14.2f}x")
    print(f"{'tracking only':<16}{tot - s['segmentation']['mean_ms']:>14.1f}{24:>16}"
          f"{24 / (tot - s['segmentation']['mean_ms']):>14.2f}x")
    pc = s["point_clouds"]["mean_ms"]
    pc_med = s["point_clouds"]["median_ms"]
    print(f"point clouds: numpy per-object reference (whole frames, as PointTrack) mean {ref['mean']:.1f} / median "
          f"{ref['median']:.1f} ms vs the embedder's batched torch step mean {pc:.1f} / median {pc_med:.1f} ms "
          f"= {ref['mean'] / pc:.1f}x (medians {ref['median'] / pc_med:.1f}x)")
    print(f"load average {run['machine']['load_average']} at the start, {H.load_average()} at the end")
    out = {"device": dev, "frames": args.frames, "objects_mean": float(np.mean(n_obj)), "stages": rows,
           "overall_ms": tot, "overall_median_ms": tot_med, "numpy_pointcloud_ref_ms": ref["mean"],
           "numpy_pointcloud_ref": ref, "segmenter": args.segmenter,
           "points": [embedder.points.n_fg, embedder.points.n_env], "threads": torch.get_num_threads()}
    p = H.write_result(Path(args.json).stem, rows, run, out_dir=Path(args.json).parent, extra=out)
    print(f"wrote {p}")


if __name__ == "__main__":
    main()
