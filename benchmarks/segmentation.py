"""SOLOv2 per-frame latency at KITTI resolution (1242x375): R18-light, R34-light (the seed
paper's model) and R50 (standard), torch eager vs onnxruntime, on this machine's CPU (and
CUDA when present, torch only).

Stages, each timed with benchmarks/_harness.py (--iters interleaved rounds after --warmup;
minimum and median of wall and CPU time):
  pre   BGR uint8 frame -> resized, normalised, padded batch (768x232 -> 768x256 for the light
        scale; 1333x402 -> 1344x416 for R50)
  net   backbone + FPN + heads: torch eager and the exported ONNX graph in onnxruntime, timed
        in alternation (same rounds), per model
  post  points NMS, dynamic conv, Matrix NMS, final masks at 1242x375 -- measured on outputs
        of the same network with the category bias raised so every local maximum passes the
        score threshold (the nms_pre=500 / max_per_img=100 worst case; random-init weights
        would otherwise leave nothing to post-process). Timed twice in the same rounds: the
        current code (upsampling only inside each kept mask's window) and the previous one
        (full-frame upsampling of every mask, `_upsample_masks(...) > thr`); the masks of the
        two are checked to be identical.
  total pre + net + post (sums of the minima).
Weights are random (latency does not depend on their values). Other processes share the
CPU: compare the rows of one run (ratios), not runs of different days. mmdetection is not
run here (not installed in this project's environment).

    python benchmarks/segmentation.py [--models r18_light r34_light r50] [--iters 5]
        [--threads 2] [--json benchmarks/results/segmentation_cpu.json]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np
import torch

import _harness as H
import motskit.models.solov2.postprocess as pp
from motskit.models.solov2 import SOLOv2, preset
from motskit.models.solov2.export import ONNXSegmenter, export_onnx, input_size_for
from motskit.models.solov2.postprocess import postprocess

FRAME_W, FRAME_H = 1242, 375


def _full_frame_post(out, metas, cfg):
    """The post-processing as it was before the windowed upsampling (the reference)."""
    real = pp._binary_masks_windowed
    pp._binary_masks_windowed = lambda soft, meta, thr: pp._upsample_masks(soft, meta) > thr
    try:
        return postprocess(out.cate_preds, out.kernel_preds, out.mask_feats, metas, cfg)
    finally:
        pp._binary_masks_windowed = real


def _ms(t, name):
    return t.summary()[name]


def bench_model(name: str, args, device: str, tmp: Path) -> dict:
    torch.manual_seed(args.seed)
    cfg = preset(name)
    model = SOLOv2(cfg).eval().to(device)
    frame = np.random.default_rng(args.seed).integers(0, 256, (FRAME_H, FRAME_W, 3), dtype=np.uint8)
    batch, metas = model.preprocess(frame, device)
    res = {"model": name, "device": device, "input": list(batch.shape[-2:]),
           "params_M": sum(p.numel() for p in model.parameters()) / 1e6}
    w, n = args.warmup, args.iters
    with torch.no_grad():
        res["pre"] = _ms(H.measure(lambda: model.preprocess(frame, device), n, w, device), "run")
        hot = SOLOv2(cfg).eval().to(device)
        hot.load_state_dict(model.state_dict())
        hot.head.cate_pred.bias.fill_(2.0)
        out = hot(batch)
        new = postprocess(out.cate_preds, out.kernel_preds, out.mask_feats, metas, cfg)[0]
        old = _full_frame_post(out, metas, cfg)[0]
        res["post_detections"] = len(new)
        res["post_identical"] = bool(len(new) == len(old) and np.array_equal(new.get_bitmaps(), old.get_bitmaps())
                                     and np.array_equal(new.scores, old.scores))
        t = H.interleaved({"post": lambda: postprocess(out.cate_preds, out.kernel_preds, out.mask_feats, metas, cfg),
                           "post, full-frame upsampling": lambda: _full_frame_post(out, metas, cfg)}, n, w, device)
        res["post"], res["post_full_frame"] = _ms(t, "post"), _ms(t, "post, full-frame upsampling")
        res["post_speedup_min"] = t.ratio("post, full-frame upsampling", "post")
        nets = {"torch": lambda: model(batch)}
        if device == "cpu" and not args.no_onnx:
            h, w_ = input_size_for(cfg, FRAME_H, FRAME_W)
            path = export_onnx(model, tmp / f"{name}.onnx", h, w_)
            seg = ONNXSegmenter(path, threads=args.threads)
            x = batch.numpy()
            ref = model(batch)
            got = seg(x)
            res["onnx_max_abs_diff"] = max(float((a - b).abs().max()) for a, b in zip(
                [*ref.cate_preds, *ref.kernel_preds, ref.mask_feats], [*got.cate_preds, *got.kernel_preds, got.mask_feats]))
            nets["onnx"] = lambda: seg(x)
        t = H.interleaved(nets, n, w, device)
    res["net_torch"] = _ms(t, "torch")
    base = res["pre"]["wall_ms"]["min"] + res["post"]["wall_ms"]["min"]
    res["total_torch_ms"] = base + res["net_torch"]["wall_ms"]["min"]
    if "onnx" in nets:
        res["net_onnx"] = _ms(t, "onnx")
        res["onnx_net_speedup_min"] = t.ratio("torch", "onnx")
        res["total_onnx_ms"] = base + res["net_onnx"]["wall_ms"]["min"]
        res["onnx_end_to_end_speedup"] = res["total_torch_ms"] / res["total_onnx_ms"]
    res["load"] = [t.load_before, t.load_after]
    return res


def bench_bundled_post(args, tmp: Path) -> dict:
    """Post-processing (current vs full-frame upsampling, interleaved) on the bundled
    checkpoint's outputs for synthetic 1242x375 frames (generator seed 1617, every kept mask:
    min score 0), the realistic case; masks checked identical."""
    import subprocess

    import cv2

    from motskit.models.solov2.checkpoint import load_segmenter

    data = tmp / "synth"
    subprocess.run([str(Path(sys.executable).with_name("motskit")), "synth", "--out", str(data), "--sequences", "1",
                    "--frames", str(args.bundled_frames), "--size", f"{FRAME_W}x{FRAME_H}", "--seed", "1617",
                    "--quiet"], check=True)
    frames = [cv2.imread(str(f)) for f in sorted((data / "training" / "image_02").rglob("*.png"))]
    model = load_segmenter(args.bundled, "cpu").eval()
    cfg = model.cfg if hasattr(model, "cfg") else model.config
    outs = []
    with torch.no_grad():
        for fr in frames:
            batch, metas = model.preprocess(fr, "cpu")
            outs.append((model(batch), metas))
    same, n = True, []
    for out, metas in outs:
        new = postprocess(out.cate_preds, out.kernel_preds, out.mask_feats, metas, cfg)[0]
        old = _full_frame_post(out, metas, cfg)[0]
        n.append(len(new))
        same &= bool(len(new) == len(old) and np.array_equal(new.get_bitmaps(), old.get_bitmaps()))

    def run(f):
        return lambda: [f(o, m) for o, m in outs]

    with torch.no_grad():
        t = H.interleaved({"post": run(lambda o, m: postprocess(o.cate_preds, o.kernel_preds, o.mask_feats, m, cfg)),
                           "post, full-frame upsampling": run(lambda o, m: _full_frame_post(o, m, cfg))},
                          args.iters, args.warmup)
    per = len(outs)
    s = t.summary()
    return {"weights": args.bundled, "frames": per, "masks_per_frame": n, "identical": same,
            "post_ms_per_frame": {k: {q: v["wall_ms"][q] / per for q in ("min", "median")} for k, v in s.items()},
            "post_cpu_ms_per_frame": {k: {q: v["cpu_ms"][q] / per for q in ("min", "median")} for k, v in s.items()},
            "speedup_min": t.ratio("post, full-frame upsampling", "post"),
            "speedup_median": t.ratio("post, full-frame upsampling", "post", "median"),
            "load": [t.load_before, t.load_after]}


def fmt(t: dict | None) -> str:
    return "-" if t is None else f"{t['wall_ms']['min']:.0f} (median {t['wall_ms']['median']:.0f})"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--models", nargs="*", default=["r18_light", "r34_light", "r50"])
    p.add_argument("--iters", type=int, default=5)
    p.add_argument("--warmup", type=int, default=1)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no-onnx", action="store_true")
    p.add_argument("--json", default=None, help="write results here (default: print only)")
    p.add_argument("--bundled", default="src/motskit/weights/solov2_tiny_synth.pt",
                   help="checkpoint for the realistic post-processing case ('' to skip)")
    p.add_argument("--bundled-frames", type=int, default=4)
    args = p.parse_args(argv)
    torch.set_num_threads(args.threads)
    run = H.record(args, seed=args.seed)
    devices = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for dev in devices:
            for name in args.models:
                print(f"[{dev}] {name} ...", file=sys.stderr, flush=True)
                rows.append(bench_model(name, args, dev, Path(tmp)))
        bundled = bench_bundled_post(args, Path(tmp)) if args.bundled else None
    table = [[r["model"], r["device"], f"{r['input'][1]}x{r['input'][0]}", f"{r['params_M']:.1f}",
              fmt(r["pre"]), fmt(r["net_torch"]), fmt(r.get("net_onnx")), fmt(r["post"]), fmt(r["post_full_frame"]),
              f"{r['post_speedup_min']:.2f}x", f"{r['total_torch_ms']:.0f}",
              f"{r['total_onnx_ms']:.0f}" if "total_onnx_ms" in r else "-",
              f"{r['onnx_end_to_end_speedup']:.2f}x" if "onnx_end_to_end_speedup" in r else "-"]
             for r in rows]
    m = run["machine"]
    print(f"SOLOv2 latency per {FRAME_W}x{FRAME_H} frame, ms: min (median) over {args.iters} interleaved rounds, "
          f"{args.threads} threads, {m['cpu_model']}, load {m['load_average']} at the start")
    print(H.table(["model", "device", "net input", "params M", "pre", "net torch", "net onnxrt", "post (worst)",
                   "post, full-frame upsampling", "post speed-up", "total torch", "total onnxrt", "onnxrt end to end"],
                  table))
    print("post-processing masks identical to the full-frame upsampling: "
          + ", ".join(f"{r['model']} {r['post_identical']} ({r['post_detections']} masks)" for r in rows))
    if bundled:
        pm = bundled["post_ms_per_frame"]
        print(f"bundled checkpoint, {bundled['frames']} synthetic frames ({bundled['masks_per_frame']} masks): post "
              f"{pm['post']['min']:.1f} ms/frame vs full-frame upsampling {pm['post, full-frame upsampling']['min']:.1f} "
              f"({bundled['speedup_min']:.2f}x, median {bundled['speedup_median']:.2f}x); identical: {bundled['identical']}")
    if args.json:
        out = Path(args.json)
        pth = H.write_result(out.stem, rows, run, out_dir=out.parent,
                             extra={"frame": [FRAME_W, FRAME_H], "bundled_post": bundled})
        print(f"wrote {pth}")
    return 0 if all(r["post_identical"] for r in rows) and (bundled is None or bundled["identical"]) else 1

if __name__ == "__main__":
    sys.exit(main())
