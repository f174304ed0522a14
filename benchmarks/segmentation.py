"""SOLOv2 per-frame latency at KITTI resolution (1242x375): R18-light, R34-light (the seed
paper's model) and R50 (standard), torch eager vs onnxruntime, on this machine's CPU (and
CUDA when present, torch only).

Stages, each timed separately per frame (mean, std, min over --iters runs after --warmup):
  pre   BGR uint8 frame -> resized, normalised, padded batch (768x232 -> 768x256 for the light
        scale; 1333x402 -> 1344x416 for R50)
  net   backbone + FPN + heads (torch eager, or the exported ONNX graph in onnxruntime);
        on the CPU the two are timed in alternation so a changing shared load hits both
  post  points NMS, dynamic conv, Matrix NMS, mask resize to 1242x375 -- measured on outputs
        of the same network with the category bias raised so every local maximum passes the
        score threshold (the nms_pre=500 / max_per_img=100 worst case; random-init weights
        would otherwise leave nothing to post-process)
  total pre + net + post.
Weights are random (latency does not depend on their values). Other processes share the
CPU, so treat the numbers as this run's, not as the hardware's.

    python benchmarks/segmentation.py [--models r18_light r34_light r50] [--iters 5]
        [--threads 2] [--json benchmarks/results/segmentation.json]
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from motskit.models.solov2 import SOLOv2, preset
from motskit.models.solov2.export import ONNXSegmenter, export_onnx, input_size_for
from motskit.models.solov2.postprocess import postprocess
from motskit.runinfo import versions, write_run_record

FRAME_W, FRAME_H = 1242, 375


def timeit(fn, warmup: int, iters: int, sync=None) -> dict:
    for _ in range(warmup):
        fn()
    ts = []
    for _ in range(iters):
        if sync:
            sync()
        t = time.perf_counter()
        fn()
        if sync:
            sync()
        ts.append((time.perf_counter() - t) * 1000)
    a = np.array(ts)
    return {"mean_ms": float(a.mean()), "std_ms": float(a.std(ddof=1)) if len(a) > 1 else 0.0,
            "min_ms": float(a.min()), "n": len(a)}


def timeit_interleaved(fns: dict, warmup: int, iters: int) -> dict:
    """Time several callables in alternation (a, b, a, b, ...) so that a shared, changing
    CPU load hits them alike; returns timeit-style stats per name."""
    for f in fns.values():
        for _ in range(warmup):
            f()
    ts = {k: [] for k in fns}
    for _ in range(iters):
        for k, f in fns.items():
            t = time.perf_counter()
            f()
            ts[k].append((time.perf_counter() - t) * 1000)
    out = {}
    for k, v in ts.items():
        a = np.array(v)
        out[k] = {"mean_ms": float(a.mean()), "std_ms": float(a.std(ddof=1)) if len(a) > 1 else 0.0,
                  "min_ms": float(a.min()), "n": len(a)}
    return out


def bench_model(name: str, args, device: str, tmp: Path) -> dict:
    torch.manual_seed(args.seed)
    cfg = preset(name)
    model = SOLOv2(cfg).eval().to(device)
    frame = np.random.default_rng(args.seed).integers(0, 256, (FRAME_H, FRAME_W, 3), dtype=np.uint8)
    sync = torch.cuda.synchronize if device.startswith("cuda") else None
    batch, metas = model.preprocess(frame, device)
    res = {"model": name, "device": device, "input": list(batch.shape[-2:]),
           "params_M": sum(p.numel() for p in model.parameters()) / 1e6}
    with torch.no_grad():
        res["pre"] = timeit(lambda: model.preprocess(frame, device), args.warmup, args.iters, sync)
        res["net_torch"] = timeit(lambda: model(batch), args.warmup, args.iters, sync)
        hot = SOLOv2(cfg).eval().to(device)
        hot.load_state_dict(model.state_dict())
        hot.head.cate_pred.bias.fill_(2.0)
        out = hot(batch)
        dets = postprocess(out.cate_preds, out.kernel_preds, out.mask_feats, metas, cfg)
        res["post_detections"] = len(dets[0])
        res["post"] = timeit(lambda: postprocess(out.cate_preds, out.kernel_preds, out.mask_feats, metas, cfg),
                             args.warmup, args.iters, sync)
    res["total_torch_ms"] = res["pre"]["mean_ms"] + res["net_torch"]["mean_ms"] + res["post"]["mean_ms"]
    if device == "cpu" and not args.no_onnx:
        h, w = input_size_for(cfg, FRAME_H, FRAME_W)
        path = export_onnx(model, tmp / f"{name}.onnx", h, w)
        seg = ONNXSegmenter(path, threads=args.threads)
        x = batch.numpy()
        with torch.no_grad():
            ref = model(batch)
        got = seg(x)
        res["onnx_max_abs_diff"] = max(float((a - b).abs().max()) for a, b in zip(
            [*ref.cate_preds, *ref.kernel_preds, ref.mask_feats], [*got.cate_preds, *got.kernel_preds, got.mask_feats]))
        with torch.no_grad():
            pair = timeit_interleaved({"torch": lambda: model(batch), "onnx": lambda: seg(x)},
                                      args.warmup, args.iters)
        res["net_torch"], res["net_onnx"] = pair["torch"], pair["onnx"]
        res["total_torch_ms"] = res["pre"]["mean_ms"] + res["net_torch"]["mean_ms"] + res["post"]["mean_ms"]
        res["total_onnx_ms"] = res["pre"]["mean_ms"] + res["net_onnx"]["mean_ms"] + res["post"]["mean_ms"]
    return res


def fmt(t: dict | None) -> str:
    return "-" if t is None else f"{t['mean_ms']:.0f} ± {t['std_ms']:.0f} (min {t['min_ms']:.0f})"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--models", nargs="+", default=["r18_light", "r34_light", "r50"])
    p.add_argument("--iters", type=int, default=5)
    p.add_argument("--warmup", type=int, default=1)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no-onnx", action="store_true")
    p.add_argument("--json", default=None, help="write results here (default: print only)")
    args = p.parse_args(argv)
    torch.set_num_threads(args.threads)
    devices = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for dev in devices:
            for name in args.models:
                print(f"[{dev}] {name} ...", file=sys.stderr, flush=True)
                rows.append(bench_model(name, args, dev, Path(tmp)))
    from tabulate import tabulate

    table = [[r["model"], r["device"], f"{r['input'][1]}x{r['input'][0]}", f"{r['params_M']:.1f}",
              fmt(r["pre"]), fmt(r["net_torch"]), fmt(r.get("net_onnx")), fmt(r["post"]),
              f"{r['total_torch_ms']:.0f}", f"{r['total_onnx_ms']:.0f}" if "total_onnx_ms" in r else "-",
              f"{r['onnx_max_abs_diff']:.1e}" if "onnx_max_abs_diff" in r else "-"]
             for r in rows]
    print(f"SOLOv2 latency per {FRAME_W}x{FRAME_H} frame, ms: mean ± std (min) over {args.iters} runs, "
          f"{args.threads} threads, {platform.processor() or platform.machine()}")
    print(tabulate(table, headers=["model", "device", "net input", "params M", "pre", "net torch", "net onnxrt",
                                   "post (worst)", "total torch", "total onnxrt", "onnx |diff|"]))
    if args.json:
        out = Path(args.json)
        out.parent.mkdir(parents=True, exist_ok=True)
        payload = {"frame": [FRAME_W, FRAME_H], "threads": args.threads, "iters": args.iters,
                   "warmup": args.warmup, "platform": platform.platform(), "versions": versions(), "results": rows}
        tmp_out = out.with_name(out.name + ".tmp")
        tmp_out.write_text(json.dumps(payload, indent=2))
        tmp_out.replace(out)
        write_run_record(out.parent, config=vars(args), seed=args.seed, name=out.stem + ".run.json")
        print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
