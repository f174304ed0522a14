"""Point-cloud generation: the batched torch builder vs numpy per-object references, two ratios.

    .venv/bin/python benchmarks/pointcloud.py [--objects 30] [--small-objects 20] [--repeats 15]
        [--threads 1] [--json benchmarks/results/pointcloud.json] [--data ROOT --seq 0000 --frames 10]

Scenes: KITTI-like objects on a 1242x375 frame (heights log-uniform 15..180 px, car/pedestrian
aspect, elliptic masks, some overlapping, some at the border), uint8 BGR image; `--objects`
(default 30) at the paper's 1000+500 points and at the CPU default 128+64, and
`--small-objects` (default 20, about what the pipeline sees per frame) at 128+64.

Two ratios per case, all variants timed in the same interleaved rounds (benchmarks/_harness.py):
  - kernel ratio: both sides are given the same tight boxes (precomputed, not timed) and do
    the same work: crops, counts, centres, sampling, features, environment categories looked
    up at the sampled pixels in the masks whose boxes meet the crop. numpy side:
    `numpy_with_boxes` below (per object, reads only the object's grown box); torch side:
    `build_point_clouds(..., boxes=...)`.
  - system ratio: what each pipeline does per frame. numpy side: the per-object reference
    `point_clouds_ref` scanning whole frames (np.nonzero over the frame per object and the
    class unions over the frame, as PointTrack's own code does); torch side: the embedder's
    path, boxes computed from the frame's RLEs inside the timed call (pycocotools toBbox; the
    RLE encoding itself is not timed).
  - masks-only ratio: both sides get only the masks (no boxes): numpy scanning whole frames
    vs torch finding the boxes itself (one pass over all masks).
  Also timed: torch reading the masks from the RLEs without decoding (RLEMasks; detections
  without bitmaps).
The numpy kernel reference is checked to give the same features as `point_clouds_ref` for the
same ranks before timing. Ratios are of the minima (and of the medians) over the rounds, of
wall time and of process CPU time (1 thread on both sides; on a shared machine the CPU-time
ratio is the one the other processes disturb least).
With --data: GT frames of a KITTI MOTS root as the pipeline benchmark sees them (RLE-only
detections, ~20 objects) at the CPU default counts (see `frames_case`). The last line is
`kernel ratio: <x>x, system ratio: <y>x` for --objects at 1000+500 on the CPU.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

import _harness as H

from motskit.data import masks as mk
from motskit.models.pointtrack.config import EmbedderConfig, PointCloudConfig, cpu_points
from motskit.models.pointtrack.embedder import build_model
from motskit.models.pointtrack.pointcloud import RLEMasks, build_point_clouds
from motskit.data.classes import IGNORE
from motskit.models.pointtrack.config import CATEGORY_CODES, LABEL_IGNORE, LABEL_OTHER_CLASS, LABEL_SAME_CLASS
from motskit.models.pointtrack.pointcloud_ref import box_code_ref, point_clouds_ref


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
    return H.time_call(fn, sync)[0]


_CODES = np.asarray(CATEGORY_CODES, dtype=np.float32)[np.array([0, LABEL_IGNORE, LABEL_OTHER_CLASS, LABEL_SAME_CLASS])]


def numpy_with_boxes(image, masks, classes, boxes, cfg: PointCloudConfig, rng=None, fg_idx=None, env_idx=None):
    """The numpy per-object reference given the tight boxes (x0, y0, x1, y1, exclusive) of all
    masks: per object, only its grown box is read (mask pixels and environment pixels in
    row-major order, as `point_clouds_ref`), and the environment categories are looked up at
    the sampled pixels in the masks whose boxes meet the crop (priority same class > other
    class > ignore > background, as the torch builder). Same features as `point_clouds_ref`
    for the same ranks. -> (fg (N, n_fg, 5), env (N, n_env, 8), box (N, 64))."""
    n = len(masks)
    H_, W_ = masks.shape[1:]
    fg = np.zeros((n, cfg.n_fg, 5), np.float32)
    env = np.zeros((n, cfg.n_env, 8), np.float32)
    box = np.zeros((n, cfg.box_dim), np.float32)
    boxes = np.asarray(boxes, dtype=np.int64)
    classes = np.asarray(classes)
    rng = np.random.default_rng() if rng is None else rng
    for i in range(n):
        x0, y0, x1, y1 = boxes[i].tolist()
        if x1 <= x0 or y1 <= y0:
            continue
        gy, gx = int(cfg.grow * (y1 - y0)), int(cfg.grow * (x1 - x0))
        cy0, cy1, cx0, cx1 = max(y0 - gy, 0), min(y1 + gy, H_), max(x0 - gx, 0), min(x1 + gx, W_)
        crop = masks[i, cy0:cy1, cx0:cx1]
        ys, xs = np.nonzero(crop)
        if not len(ys):
            continue
        ys, xs = ys + cy0, xs + cx0
        cy, cx = ys.mean(), xs.mean()
        fi = rng.integers(0, len(ys), cfg.n_fg) if fg_idx is None else np.asarray(fg_idx[i])
        py, px = ys[fi], xs[fi]
        fg[i, :, :3] = image[py, px].astype(np.float32) / np.float32(255.0)
        fg[i, :, 3] = ((py - cy) / cfg.offset_scale).astype(np.float32)
        fg[i, :, 4] = ((px - cx) / cfg.offset_scale).astype(np.float32)
        ey, ex = np.nonzero(~crop)
        if len(ey):
            ei = rng.integers(0, len(ey), cfg.n_env) if env_idx is None else np.asarray(env_idx[i])
            qy, qx = ey[ei] + cy0, ex[ei] + cx0
            env[i, :, :3] = image[qy, qx].astype(np.float32) / np.float32(255.0)
            env[i, :, 3] = ((qy - cy) / cfg.offset_scale).astype(np.float32)
            env[i, :, 4] = ((qx - cx) / cfg.offset_scale).astype(np.float32)
            meet = np.flatnonzero((boxes[:, 0] < cx1) & (boxes[:, 1] < cy1) & (boxes[:, 2] > cx0)
                                  & (boxes[:, 3] > cy0) & (boxes[:, 2] > boxes[:, 0]) & (boxes[:, 3] > boxes[:, 1]))
            lab = np.zeros(cfg.n_env, np.int64)
            for j in meet.tolist():
                if j == i:
                    continue
                same = classes[j] == classes[i]
                pr = 3 if same else (0 if not cfg.class_aware else (1 if classes[j] == IGNORE else 2))
                if pr:
                    np.maximum(lab, masks[j, qy, qx] * pr, out=lab)
            env[i, :, 5:] = _CODES[lab]
        box[i] = box_code_ref((x0, y0, x1, y1), (H_, W_), cfg)
    return fg, env, box


def check_kernel_reference(img, masks, classes, cfg) -> None:
    """numpy_with_boxes == point_clouds_ref for the same ranks (else the kernel ratio is void)."""
    ref_fg, ref_env, ref_box = point_clouds_ref(img, masks, classes, cfg, rng=np.random.default_rng(1))
    # the reference draws ranks per object, fg then env: replay them with the same generator
    rng = np.random.default_rng(1)
    fgi, eni = [], []
    boxes = mk.rle_boxes(mk.encode(masks)).astype(np.int64)
    for i, m in enumerate(masks):
        ys, xs = np.nonzero(m)
        x0, y0, x1, y1 = boxes[i]
        gy, gx = int(cfg.grow * (y1 - y0)), int(cfg.grow * (x1 - x0))
        crop = m[max(y0 - gy, 0):min(y1 + gy, m.shape[0]), max(x0 - gx, 0):min(x1 + gx, m.shape[1])]
        fgi.append(rng.integers(0, len(ys), cfg.n_fg))
        eni.append(rng.integers(0, max(int((~crop).sum()), 1), cfg.n_env))
    fg, env, box = numpy_with_boxes(img, masks, classes, boxes, cfg, fg_idx=fgi, env_idx=eni)
    for a, b, what in ((fg, ref_fg, "fg"), (env, ref_env, "env"), (box, ref_box, "box")):
        if not np.array_equal(a, b):
            raise AssertionError(f"numpy_with_boxes differs from point_clouds_ref ({what})")


def compare(img, masks, classes, cfg: PointCloudConfig, repeats: int, dev=torch.device("cpu")):
    """Interleaved timings of every variant on one frame -> harness Timings."""
    rles = mk.encode(masks)
    boxes_np = mk.rle_boxes(rles).astype(np.int64)
    it, mt, ct = (torch.from_numpy(a).to(dev) for a in (img, masks, classes))
    boxes_t = torch.from_numpy(boxes_np).to(dev)
    g = torch.Generator(device=dev).manual_seed(0)
    rng = np.random.default_rng(0)

    def rle_boxes():
        return torch.from_numpy(mk.rle_boxes(rles).astype(np.int64)).to(dev)

    size = masks.shape[1:]
    runs = {
        "torch, given boxes": lambda: build_point_clouds(it, mt, ct, cfg, g, boxes=boxes_t),
        "torch, boxes from RLEs": lambda: build_point_clouds(it, mt, ct, cfg, g, boxes=rle_boxes()),
        "torch, boxes from masks": lambda: build_point_clouds(it, mt, ct, cfg, g),
        "torch, RLEs only": lambda: build_point_clouds(it, RLEMasks(rles, size, dev), ct, cfg, g, boxes=rle_boxes()),
    }
    if dev.type == "cpu":
        runs = {"numpy, given boxes": lambda: numpy_with_boxes(img, masks, classes, boxes_np, cfg, rng=rng),
                "numpy, whole frames": lambda: point_clouds_ref(img, masks, classes, cfg, rng=rng), **runs}
    return H.interleaved(runs, repeats=repeats, warmup=2, device=dev)


def kernel_breakdown(img, masks, classes, cfg: PointCloudConfig, repeats: int) -> dict:
    """Where the torch kernel's time goes (CPU time, 1 thread): the box statistics (counts and
    centres of mass from the tight boxes), the acceptance sampler, and the rest (colour, offset
    and category features, host geometry, box codes), each call of the kernel (given boxes)
    following a call of the numpy kernel reference, as in the interleaved comparison (so the
    caches are as cold as there). Measured by wrapping the kernel's two internal steps; the
    wrappers are removed afterwards. -> medians and minima in ms."""
    import time

    import motskit.models.pointtrack.pointcloud as pcm

    acc = {"box_stats": 0.0, "sampler": 0.0}
    real = {"box_stats": pcm._Bitmaps.box_stats, "sampler": pcm._accept_sample}

    def wrap(name):
        def f(*a, **kw):
            c0 = time.process_time()
            try:
                return real[name](*a, **kw)
            finally:
                acc[name] += time.process_time() - c0
        return f

    boxes_np = mk.rle_boxes(mk.encode(masks)).astype(np.int64)
    it, mt, ct, bt = (torch.from_numpy(a) for a in (img, masks, classes, boxes_np))
    g, rng = torch.Generator().manual_seed(0), np.random.default_rng(0)
    out = {k: [] for k in ("total", "box_stats", "sampler", "features_and_host", "numpy_kernel_reference")}
    pcm._Bitmaps.box_stats, pcm._accept_sample = wrap("box_stats"), wrap("sampler")
    try:
        for i in range(repeats + 1):
            c0 = time.process_time()
            numpy_with_boxes(img, masks, classes, boxes_np, cfg, rng=rng)
            c1 = time.process_time()
            acc.update(box_stats=0.0, sampler=0.0)
            build_point_clouds(it, mt, ct, cfg, g, boxes=bt)
            c2 = time.process_time()
            if i:  # the first round warms up
                out["numpy_kernel_reference"].append(c1 - c0)
                out["total"].append(c2 - c1)
                out["box_stats"].append(acc["box_stats"])
                out["sampler"].append(acc["sampler"])
                out["features_and_host"].append(c2 - c1 - acc["box_stats"] - acc["sampler"])
    finally:
        pcm._Bitmaps.box_stats, pcm._accept_sample = real["box_stats"], real["sampler"]
    return {k: {"median_ms": 1e3 * float(np.median(v)), "min_ms": 1e3 * float(np.min(v))} for k, v in out.items()}


def case_row(n, cfg, masks, t) -> dict:
    s = t.summary()

    def pair(num, den):
        return {"numpy_ms": s[num]["wall_ms"], "torch_ms": s[den]["wall_ms"],
                "ratio_min": t.ratio(num, den, "min"), "ratio_median": t.ratio(num, den, "median"),
                # process CPU time (1 thread on both sides): less sensitive to the other processes'
                # preemption than wall time on a shared machine
                "numpy_cpu_ms": s[num]["cpu_ms"], "torch_cpu_ms": s[den]["cpu_ms"],
                "ratio_cpu_min": t.ratio(num, den, "min", "cpu"), "ratio_cpu_median": t.ratio(num, den, "median", "cpu")}

    return {"objects": n, "points": [cfg.n_fg, cfg.n_env], "mask_pixels": int(masks.sum()),
            "kernel": pair("numpy, given boxes", "torch, given boxes"),
            "system": pair("numpy, whole frames", "torch, boxes from RLEs"),
            "masks_only": pair("numpy, whole frames", "torch, boxes from masks"),
            "torch_boxes_from_masks_ms": s["torch, boxes from masks"]["wall_ms"],
            "torch_rles_only_ms": s["torch, RLEs only"]["wall_ms"],
            "load": [t.load_before, t.load_after], "timings_ms": s}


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
    ap.add_argument("--no-network", action="store_true", help="skip the embedding network's forward time")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    run = H.record(args, seed=0)
    paper, small = PointCloudConfig(), cpu_points()
    big = scene(args.objects)
    cases = [(args.objects, paper, big), (args.objects, small, big), (args.small_objects, small, scene(args.small_objects, 1))]
    for _, cfg, (img, masks, classes) in cases:
        check_kernel_reference(img, masks, classes, cfg)
    rows = [case_row(n, cfg, masks, compare(img, masks, classes, cfg, args.repeats)) for n, cfg, (img, masks, classes) in cases]
    frames = frames_case(args.data, args.seq, args.frames, small, args.repeats) if args.data else None

    gpu = []  # the GPU figure when there is one
    if torch.cuda.is_available():
        for n, cfg, (img, masks, classes) in cases:
            t = compare(img, masks, classes, cfg, args.repeats, torch.device("cuda"))
            gpu.append({"objects": n, "points": [cfg.n_fg, cfg.n_env], "device": torch.cuda.get_device_name(0),
                        "timings_ms": t.summary()})

    img, masks, classes = big
    breakdown = kernel_breakdown(img, masks, classes, paper, args.repeats)

    net_rows = {}
    if not args.no_network:  # embedding network forward for the --objects objects (per-class model, eval mode)
        img, masks, classes = big
        it, mt, ct = (torch.from_numpy(a) for a in (img, masks, classes))
        model = build_model(EmbedderConfig(mode="per_class")).eval()
        g = torch.Generator().manual_seed(0)
        for label, pcfg in ((f"paper {paper.n_fg}+{paper.n_env}", paper), (f"CPU default {small.n_fg}+{small.n_env}", small)):
            pc = build_point_clouds(it, mt, ct, pcfg, g)
            with torch.no_grad():
                t = H.measure(lambda: model(pc.fg, pc.env, pc.box, ct), repeats=max(3, args.repeats // 5))
            net_rows[label] = t.summary()["run"]["wall_ms"]

    m = run["machine"]
    print(f"1242x375 frames, torch threads {args.threads}, {m['cpu_model']}, {m['cpus']} CPUs, "
          f"load average {m['load_average']} at the start")
    hdr = ["objects", "points", "mask px", "numpy, boxes ms", "torch, boxes ms", "kernel ratio", "kernel ratio, CPU",
           "numpy, whole frames ms", "torch, RLE boxes ms", "system ratio", "torch, boxes from masks ms",
           "torch, RLEs only ms"]
    print("minima over interleaved rounds (ratios: of the minima; of the medians in brackets)")
    print(H.table(hdr, [[r["objects"], f"{r['points'][0]}+{r['points'][1]}", r["mask_pixels"],
                         r["kernel"]["numpy_ms"]["min"], r["kernel"]["torch_ms"]["min"],
                         f"{r['kernel']['ratio_min']:.1f}x ({r['kernel']['ratio_median']:.1f}x)",
                         f"{r['kernel']['ratio_cpu_min']:.1f}x ({r['kernel']['ratio_cpu_median']:.1f}x)",
                         r["system"]["numpy_ms"]["min"], r["system"]["torch_ms"]["min"],
                         f"{r['system']['ratio_min']:.1f}x ({r['system']['ratio_median']:.1f}x)",
                         r["torch_boxes_from_masks_ms"]["min"], r["torch_rles_only_ms"]["min"]] for r in rows]))
    for r in gpu:
        print(f"cuda {r['objects']} objects {r['points'][0]}+{r['points'][1]}: "
              + ", ".join(f"{k} {v['wall_ms']['min']:.2f} ms" for k, v in r["timings_ms"].items()))
    if not gpu:
        print("GPU: not measured (no CUDA device)")
    if frames:
        fm = frames["mean_of_median_ms"]
        ref, rb, ro, dec = (fm[k] for k in ("numpy reference (per object)", "torch (boxes from RLEs)",
                                            "torch (RLEs only)", "decode"))
        print(f"GT frames {frames['data']}/{frames['sequence']}: {frames['frames']} frames, "
              f"{frames['objects_mean']:.1f} objects, {frames['points'][0]}+{frames['points'][1]} points, mean of "
              f"per-frame medians: numpy reference {ref:.2f} ms (+ RLE decode {dec:.2f} ms); torch on the "
              f"bitmaps {rb:.2f} ms ({ref / rb:.1f}x); torch on the RLEs, no decode, {ro:.2f} ms "
              f"({(ref + dec) / ro:.1f}x against reference + decode)")
    print(f"torch kernel, {args.objects} objects, {paper.n_fg}+{paper.n_env} points, CPU time medians (each after a "
          f"numpy kernel call): " + ", ".join(f"{k} {v['median_ms']:.2f} ms" for k, v in breakdown.items()))
    if net_rows:
        print(f"embedding network, {args.objects} objects (min ms): "
              + ", ".join(f"{k} {v['min']:.1f}" for k, v in net_rows.items()))
    head = rows[0]
    p = H.write_result(Path(args.json).stem, rows, run, out_dir=Path(args.json).parent,
                       extra={"kernel_ratio": head["kernel"]["ratio_min"], "system_ratio": head["system"]["ratio_min"],
                              "kernel_ratio_cpu": head["kernel"]["ratio_cpu_min"], "kernel_breakdown_cpu": breakdown,
                              "gt_frames": frames, "gpu": gpu, "network_ms": net_rows, "threads": args.threads})
    print(f"wrote {p}")
    print(f"kernel ratio: {head['kernel']['ratio_min']:.1f}x, system ratio: {head['system']['ratio_min']:.1f}x")


if __name__ == "__main__":
    main()
