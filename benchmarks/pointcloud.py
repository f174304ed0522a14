"""Point-cloud generation: batched torch (all objects in one pass) vs the numpy per-object
reference (as PointTrack did it), 30 objects on a 1242x375 frame, in one run; plus the
embedding network's forward time for the 30 objects.

    .venv/bin/python benchmarks/pointcloud.py [--objects 30] [--repeats 15] [--threads 1]
        [--device cpu] [--json benchmarks/results/pointcloud.json]

The scene: KITTI-like objects (heights log-uniform 15..180 px, car/pedestrian aspect,
elliptic masks, some overlapping, some at the border), uint8 BGR image. Both sides get the
image and the (N, H, W) masks and compute boxes, crops, centres, sampling and features;
"torch (RLE boxes)" is the embedder's path, where the boxes come from the RLEs. Times are
medians over interleaved repeats. The last line is `speedup: <numpy / torch>x` on the CPU.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np
import torch

from motskit.data import masks as mk
from motskit.models.pointtrack.config import EmbedderConfig, PointCloudConfig, cpu_points
from motskit.models.pointtrack.embedder import build_model
from motskit.models.pointtrack.pointcloud import build_point_clouds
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--objects", type=int, default=30)
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--threads", type=int, default=1, help="torch CPU threads (numpy is single-threaded)")
    ap.add_argument("--json", default="benchmarks/results/pointcloud.json")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    img, masks, classes = scene(args.objects)
    cfg = PointCloudConfig()  # the paper's 1000 + 500 points
    boxes = mk.rle_boxes(mk.encode(masks)).astype(np.int64)
    it, mt, ct, bt = (torch.from_numpy(a) for a in (img, masks, classes, boxes))
    g = torch.Generator().manual_seed(0)
    rng = np.random.default_rng(0)
    runs = {
        "numpy reference (per object)": lambda: point_clouds_ref(img, masks, classes, cfg, rng=rng),
        "torch batched (boxes from masks)": lambda: build_point_clouds(it, mt, ct, cfg, g),
        "torch batched (RLE boxes)": lambda: build_point_clouds(it, mt, ct, cfg, g, boxes=bt),
    }
    for f in runs.values():  # warm-up
        f()
    times = {k: [] for k in runs}
    for _ in range(args.repeats):
        for k, f in runs.items():
            times[k].append(timed(f))
    med = {k: float(np.median(v)) * 1e3 for k, v in times.items()}

    # GPU figure when there is one
    gpu = {}
    if torch.cuda.is_available():
        dev = torch.device("cuda")
        itg, mtg, ctg, btg = it.to(dev), mt.to(dev), ct.to(dev), bt.to(dev)
        gg = torch.Generator(device=dev).manual_seed(0)
        for name, f in (("cuda batched (boxes from masks)", lambda: build_point_clouds(itg, mtg, ctg, cfg, gg)),
                        ("cuda batched (RLE boxes)", lambda: build_point_clouds(itg, mtg, ctg, cfg, gg, boxes=btg))):
            for _ in range(3):
                f()
            gpu[name] = float(np.median([timed(f, torch.cuda.synchronize) for _ in range(args.repeats)])) * 1e3

    # embedding network forward for the 30 objects (one per-class model; eval mode)
    net_rows = []
    model = build_model(EmbedderConfig(mode="per_class")).eval()
    for label, pcfg in (("paper 1000+500", cfg), (f"CPU default {cpu_points().n_fg}+{cpu_points().n_env}", cpu_points())):
        pc = build_point_clouds(it, mt, ct, pcfg, g, boxes=bt)
        with torch.no_grad():
            model(pc.fg, pc.env, pc.box, ct)
            ts = [timed(lambda: model(pc.fg, pc.env, pc.box, ct)) for _ in range(max(3, args.repeats // 5))]
        net_rows.append((label, float(np.median(ts)) * 1e3))

    fg_px = int(masks.sum())
    print(f"{args.objects} objects on a {img.shape[1]}x{img.shape[0]} frame, {fg_px} mask pixels, "
          f"{cfg.n_fg}+{cfg.n_env} points, torch threads {args.threads}, {platform.processor() or platform.machine()}")
    print(f"{'point clouds':40s} {'median ms':>10s}")
    for k, v in {**med, **gpu}.items():
        print(f"{k:40s} {v:10.2f}")
    print(f"{'embedding network, 30 objects':40s} {'median ms':>10s}")
    for k, v in net_rows:
        print(f"{k:40s} {v:10.1f}")
    ref = med["numpy reference (per object)"]
    speed = ref / med["torch batched (boxes from masks)"]
    speed_rle = ref / med["torch batched (RLE boxes)"]
    out = {"objects": args.objects, "mask_pixels": fg_px, "points": [cfg.n_fg, cfg.n_env], "threads": args.threads,
           "median_ms": med, "gpu_median_ms": gpu, "network_ms": dict(net_rows), "speedup": speed,
           "speedup_rle_boxes": speed_rle, "torch": torch.__version__, "platform": platform.platform()}
    p = Path(args.json)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(out, indent=2))
    print(f"speedup with RLE boxes: {speed_rle:.1f}x")
    print(f"speedup: {speed:.1f}x")


if __name__ == "__main__":
    main()
