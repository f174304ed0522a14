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
the result with the run record of benchmarks/_harness.py (command, commit, load, CPU).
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
from motskit.pipeline import StageTimer, bundled_weights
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
            t0 = timer.start()
            clouds = embedder.point_clouds(img, det)
            t0 = timer.stop("point_clouds", t0)
            det.embeddings = embedder.embed_clouds(clouds)
            t0 = timer.stop("embedding", t0)
            tracker.update(det)
            timer.stop("association", t0)
            r0 = time.perf_counter()
            point_clouds_ref(img, bitmaps, det.classes, embedder.points, rng=np.random.default_rng(t))
            ref_ms.append((time.perf_counter() - r0) * 1000)
    s = timer.summary()
    rows = []
    print(f"per-frame latency, {args.frames} frames 1242x375, {np.mean(n_obj):.1f} objects/frame (max {max(n_obj)}), "
          f"device {dev}, points {embedder.points.n_fg}+{embedder.points.n_env}, torch threads {torch.get_num_threads()}")
    print(f"{'stage':<16}{'motskit ms':>14}{'paper V100 ms':>16}{'paper/motskit':>15}")
    tot = 0.0
    for k, (p_mean, p_std) in PAPER_V100_MS.items():
        m, sd = s[k]["mean_ms"], s[k]["std_ms"]
        tot += m
        rows.append({"stage": k, "mean_ms": m, "std_ms": sd, "paper_ms": p_mean, "paper_std_ms": p_std})
        print(f"{k:<16}{m:>8.1f} ±{sd:>5.1f}{p_mean:>10} ±{p_std:>3}{p_mean / m:>14.2f}x")
    print(f"{'overall':<16}{tot:>14.1f}{92:>16}{92 / tot:>14.2f}x")
    print(f"{'tracking only':<16}{tot - s['segmentation']['mean_ms']:>14.1f}{24:>16}"
          f"{24 / (tot - s['segmentation']['mean_ms']):>14.2f}x")
    pc = s["point_clouds"]["mean_ms"]
    print(f"point clouds: numpy per-object reference {np.mean(ref_ms):.1f} ms vs batched torch {pc:.1f} ms "
          f"= {np.mean(ref_ms) / pc:.1f}x")
    out = {"device": dev, "frames": args.frames, "objects_mean": float(np.mean(n_obj)), "stages": rows,
           "overall_ms": tot, "numpy_pointcloud_ref_ms": float(np.mean(ref_ms)),
           "segmenter": args.segmenter, "points": [embedder.points.n_fg, embedder.points.n_env]}
    p = H.write_result(Path(args.json).stem, rows, run, out_dir=Path(args.json).parent, extra=out)
    print(f"wrote {p}")


if __name__ == "__main__":
    main()
