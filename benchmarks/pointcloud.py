"""Point-cloud generation: batched torch (all objects in one pass) vs the numpy per-object
reference (as PointTrack did it), in one run; plus the embedding network's forward time.

    .venv/bin/python benchmarks/pointcloud.py [--objects 30] [--small-objects 20] [--repeats 15]
        [--threads 1] [--json benchmarks/results/pointcloud.json] [--data ROOT --seq 0000 --frames 10]

Scenes: KITTI-like objects on a 1242x375 frame (heights log-uniform 15..180 px, car/pedestrian
aspect, elliptic masks, some overlapping, some at the border), uint8 BGR image; `--objects`
(default 30) at the paper's 1000+500 points and at the CPU default 128+64, and
`--small-objects` (default 20, about what the pipeline sees per frame) at 128+64.

Both sides get the image and the (N, H, W) masks and compute boxes, crops, centres, sampling
and features. Torch rows:
  - "boxes from masks": the builder finds the boxes itself (one pass over all masks);
  - "boxes from RLEs": the embedder's path: the boxes come from the frame's RLEs (what the
    Detections container holds and the tracker uses anyway); the timed call includes
    computing them from the RLEs (pycocotools toBbox), the RLE encoding itself is not timed;
  - "RLEs only" (no speedup column): the embedder's path for detections without bitmaps
    (files, ground truth): the masks are read from the RLEs without decoding (RLEMasks,
    built inside the timed call), while the reference would first need decoded bitmaps.
With --data: GT frames of a KITTI MOTS root as the pipeline benchmark sees them (RLE-only
detections, ~20 objects) at the CPU default counts (see `frames_case`).
Times are medians over interleaved repeats, with the load average next to them. The last
line is `speedup: <numpy / torch (boxes from RLEs)>x` for --objects at 1000+500 on the CPU;
the line before gives the same ratio with the boxes from the masks.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np
import torch

from motskit.data import masks as mk
from motskit.models.pointtrack.config import EmbedderConfig, PointCloudConfig, cpu_points
from motskit.models.pointtrack.embedder import build_model
from motskit.models.pointtrack.pointcloud import RLEMasks, build_point_clouds
from motskit.models.pointtrack.pointcloud_ref import point_clouds_ref


def scene(n: int, seed: int = 0, H: int = 375, W: int = 1242):
    rng = np.random.default_rng(seed)
    img = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
    masks = np.zeros((n, H, W), bool)
    classes = np.where(rng.random(n) < 0.7, 1, 2)
    for i in range(n):
        h = int(np.exp(rng.uniform(np.log(15), np.log(180))))
        w = int(h * (rng.uniform(1.2, 2.4) if classes[i] == 1 else rng.uniform(0.3, 0.5)))
        h, w = min(h, H - 1), max(min(w, W - 1), 3)
        y = int(rng.integers(0, H - h))
        x = int(rng.integers(-w // 4, W - 3 * w // 4))
        yy, xx = np.mgrid[:h, :w]
        e = ((yy - h / 2) ** 2 / (h / 2) ** 2 + (xx - w / 2) ** 2 / (w / 2) ** 2) < 1
        x0, x1 = max(x, 0), min(x + w, W)
        masks[i, y:y + h, x0:x1] = e[:, x0 - x:x1 - x]
    return img, masks, classes


def timed(fn, sync=None):
    if sync:
        sync()
    t0 = time.perf_counter()
    fn()
    if sync:
        sync()
    return time.perf_counter() - t0


def compare(img, masks, classes, cfg: PointCloudConfig, repeats: int, dev=torch.device("cpu")) -> dict:
    """Median ms of the numpy reference and the two torch variants (same frame, interleaved)."""
    rles = mk.encode(masks)
    it, mt, ct = (torch.from_numpy(a).to(dev) for a in (img, masks, classes))
    sync = torch.cuda.synchronize if dev.type == "cuda" else None
    g = torch.Generator(device=dev).manual_seed(0)
    rng = np.random.default_rng(0)

    def rle_boxes():
        return torch.from_numpy(mk.rle_boxes(rles).astype(np.int64)).to(dev)

    size = masks.shape[1:]
    runs = {
        "torch (boxes from masks)": lambda: build_point_clouds(it, mt, ct, cfg, g),
        "torch (boxes from RLEs)": lambda: build_point_clouds(it, mt, ct, cfg, g, boxes=rle_boxes()),
        "torch (RLEs only)": lambda: build_point_clouds(it, RLEMasks(rles, size, dev), ct, cfg, g, boxes=rle_boxes()),
    }
    if dev.type == "cpu":
        runs = {"numpy reference (per object)": lambda: point_clouds_ref(img, masks, classes, cfg, rng=rng), **runs}
    for f in runs.values():  # warm-up
        f()
        f()
    times = {k: [] for k in runs}
    for _ in range(repeats):
        for k, f in runs.items():
            times[k].append(timed(f, sync))
    return {k: float(np.median(v)) * 1e3 for k, v in times.items()}, {k: float(np.min(v)) * 1e3 for k, v in times.items()}


def frames_case(root, seq, n_frames, cfg, repeats) -> dict:
    """The pipeline's case on real frames of a KITTI MOTS root (GT masks as RLE-only
    Detections, ignore regions dropped, ~20 objects): per frame, the medians of the numpy
    reference (on decoded bitmaps), the torch builder on the same bitmaps, the torch builder
    on the RLEs (no decoding; what the embedder does with RLE-only detections), and the RLE
    decode itself; averaged over the frames."""
    from motskit.data.classes import IGNORE
    from motskit.data.kitti_mots import KittiMOTSLayout

    lay = KittiMOTSLayout(root)
    gt = lay.load_gt(seq)
    ts = sorted(gt.frames)[:n_frames]
    acc = {k: [] for k in ("decode", "numpy reference (per object)", "torch (boxes from RLEs)", "torch (RLEs only)")}
    n_obj = []
    g = torch.Generator().manual_seed(0)
    for t in ts:
        d = gt.frames[t].select(gt.frames[t].classes != IGNORE)
        if not len(d):
            continue
        n_obj.append(len(d))
        img = lay.read_image(seq, t)
        rles = d.get_rles()
        bm = mk.decode(rles, (d.height, d.width))
        it, mt, ct = torch.from_numpy(img), torch.from_numpy(bm), torch.from_numpy(d.classes)
        rng = np.random.default_rng(t)
        runs = {
            "decode": lambda: mk.decode(rles, (d.height, d.width)),
            "numpy reference (per object)": lambda: point_clouds_ref(img, bm, d.classes, cfg, rng=rng),
            "torch (boxes from RLEs)": lambda: build_point_clouds(
                it, mt, ct, cfg, g, boxes=torch.from_numpy(mk.rle_boxes(rles).astype(np.int64))),
            "torch (RLEs only)": lambda: build_point_clouds(
                it, RLEMasks(rles, (d.height, d.width)), ct, cfg, g,
                boxes=torch.from_numpy(mk.rle_boxes(rles).astype(np.int64))),
        }
        for f in runs.values():
            f()
        tt = {k: [] for k in runs}
        for _ in range(max(3, repeats // 3)):
            for k, f in runs.items():
                tt[k].append(timed(f))
        for k in runs:
            acc[k].append(float(np.median(tt[k])) * 1e3)
    out = {k: float(np.mean(v)) for k, v in acc.items()}
    return {"data": str(root), "sequence": seq, "frames": len(n_obj), "objects_mean": float(np.mean(n_obj)),
            "points": [cfg.n_fg, cfg.n_env], "mean_of_median_ms": out}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--objects", type=int, default=30)
    ap.add_argument("--small-objects", type=int, default=20)
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--threads", type=int, default=1, help="torch CPU threads (numpy is single-threaded)")
    ap.add_argument("--json", default="benchmarks/results/pointcloud.json")
    ap.add_argument("--data", default=None, help="also time GT frames of this KITTI MOTS root (RLE-only detections)")
    ap.add_argument("--seq", default="0000")
    ap.add_argument("--frames", type=int, default=10)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    paper, small = PointCloudConfig(), cpu_points()
    big = scene(args.objects)
    cases = [(args.objects, paper, big), (args.objects, small, big), (args.small_objects, small, scene(args.small_objects, 1))]
    load0 = os.getloadavg()[0]
    rows = []
    for n, cfg, (img, masks, classes) in cases:
        med, low = compare(img, masks, classes, cfg, args.repeats)
        ref = med["numpy reference (per object)"]
        rows.append({"objects": n, "points": [cfg.n_fg, cfg.n_env], "mask_pixels": int(masks.sum()), "median_ms": med,
                     "min_ms": low, "speedup_rle_boxes_of_minima": low["numpy reference (per object)"] / low["torch (boxes from RLEs)"],
                     "speedup_boxes_from_masks": ref / med["torch (boxes from masks)"],
                     "speedup_boxes_from_rles": ref / med["torch (boxes from RLEs)"]})
    frames = frames_case(args.data, args.seq, args.frames, small, args.repeats) if args.data else None
    load1 = os.getloadavg()[0]

    gpu = []  # the GPU figure when there is one
    if torch.cuda.is_available():
        for n, cfg, (img, masks, classes) in cases:
            gpu.append({"objects": n, "points": [cfg.n_fg, cfg.n_env],
                        "median_ms": compare(img, masks, classes, cfg, args.repeats, torch.device("cuda"))[0]})

    # embedding network forward for the --objects objects (one per-class model; eval mode)
    img, masks, classes = big
    it, mt, ct = (torch.from_numpy(a) for a in (img, masks, classes))
    net_rows = []
    model = build_model(EmbedderConfig(mode="per_class")).eval()
    g = torch.Generator().manual_seed(0)
    for label, pcfg in ((f"paper {paper.n_fg}+{paper.n_env}", paper), (f"CPU default {small.n_fg}+{small.n_env}", small)):
        pc = build_point_clouds(it, mt, ct, pcfg, g)
        with torch.no_grad():
            model(pc.fg, pc.env, pc.box, ct)
            ts = [timed(lambda: model(pc.fg, pc.env, pc.box, ct)) for _ in range(max(3, args.repeats // 5))]
        net_rows.append((label, float(np.median(ts)) * 1e3))

    print(f"1242x375 frames, torch threads {args.threads}, {platform.processor() or platform.machine()}, "
          f"load average {load0:.2f} -> {load1:.2f}")
    hdr = (f"| objects | points | mask px | numpy ref ms | torch, boxes from masks ms | torch, boxes from RLEs ms "
           f"| speedup (masks) | speedup (RLE boxes) | torch, RLEs only ms |")
    print(hdr)
    print("|" + "---|" * 9)
    for r in rows:
        m = r["median_ms"]
        print(f"| {r['objects']} | {r['points'][0]}+{r['points'][1]} | {r['mask_pixels']} "
              f"| {m['numpy reference (per object)']:.2f} | {m['torch (boxes from masks)']:.2f} "
              f"| {m['torch (boxes from RLEs)']:.2f} | {r['speedup_boxes_from_masks']:.1f}x "
              f"| {r['speedup_boxes_from_rles']:.1f}x | {m['torch (RLEs only)']:.2f} |")
    if gpu:
        for r in gpu:
            print(f"cuda {r['objects']} objects {r['points'][0]}+{r['points'][1]}: "
                  + ", ".join(f"{k} {v:.2f} ms" for k, v in r["median_ms"].items()))
    else:
        print("GPU: not measured (no CUDA device)")
    if frames:
        m = frames["mean_of_median_ms"]
        ref, rb, ro, dec = (m[k] for k in ("numpy reference (per object)", "torch (boxes from RLEs)",
                                           "torch (RLEs only)", "decode"))
        print(f"GT frames {frames['data']}/{frames['sequence']}: {frames['frames']} frames, "
              f"{frames['objects_mean']:.1f} objects, {frames['points'][0]}+{frames['points'][1]} points, mean of "
              f"per-frame medians: numpy reference {ref:.2f} ms (+ RLE decode {dec:.2f} ms); torch on the "
              f"bitmaps {rb:.2f} ms ({ref / rb:.1f}x); torch on the RLEs, no decode, {ro:.2f} ms "
              f"({(ref + dec) / ro:.1f}x against reference + decode)")
    print(f"embedding network, {args.objects} objects (median ms): "
          + ", ".join(f"{k} {v:.1f}" for k, v in net_rows))
    head = rows[0]
    out = {"rows": rows, "gt_frames": frames, "gpu": gpu, "network_ms": dict(net_rows), "threads": args.threads,
           "load_average": [load0, load1], "speedup": head["speedup_boxes_from_rles"],
           "speedup_boxes_from_masks": head["speedup_boxes_from_masks"], "torch": torch.__version__,
           "platform": platform.platform()}
    p = Path(args.json)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(out, indent=2))
    print(f"ratio of the minima (less sensitive to a shared CPU): " + ", ".join(
        f"{r['objects']} obj {r['points'][0]}+{r['points'][1]} {r['speedup_rle_boxes_of_minima']:.1f}x" for r in rows))
    print(f"speedup with the boxes from the masks: {head['speedup_boxes_from_masks']:.1f}x")
    print(f"speedup: {head['speedup_boxes_from_rles']:.1f}x")


if __name__ == "__main__":
    main()
