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
        current code (`decode_single`: chunked candidate maps, same-label Matrix NMS products,
        final masks by chunk or inside each kept mask's window) and the reference
        (`decode_single_reference`: the plain steps with full-frame upsampling of every mask,
        as before; JSON keys "post_full_frame"); masks and scores are checked identical.
  total pre + net + post (sums of the minima).
Weights are random (latency does not depend on their values). Other processes share the
CPU: compare the rows of one run (ratios), not runs of different days.

    python benchmarks/segmentation.py [--models r18_light r34_light r50] [--iters 5]
        [--threads 2] [--json benchmarks/results/segmentation_cpu.json]

mmdetection as the reference (--mmdet DIR; instead of the above). mmdet is never imported by
motskit nor needed by its tests; install it apart, with no dependencies resolved:

    pip install --target /tmp/mmdet_site --no-deps mmdet==3.3.0 mmengine==0.10.7 mmcv-lite==2.1.0 \
        addict yapf platformdirs termcolor terminaltables rich matplotlib pyparsing cycler \
        python-dateutil kiwisolver fonttools shapely six
    # mmcv-lite has no compiled ops; SOLOv2 without DCN needs none, so a stub lets mmcv import:
    printf 'def __getattr__(name):\n    if name.startswith("__"):\n        raise AttributeError(name)\n    def _missing(*a, **k):\n        raise RuntimeError("mmcv._ext." + name + ": not installed (mmcv-lite stub)")\n    return _missing\n' > /tmp/mmdet_site/mmcv/_ext.py
    python benchmarks/segmentation.py --mmdet /tmp/mmdet_site --models r18_light r50 --threads 1 \
        --iters 5 --json benchmarks/results/segmentation_mmdet.json

(torch, numpy and OpenCV come from this environment.) Per model: mmdet's own SOLOv2 config
(configs/solov2/..., from mmdet's .mim copy) with a `--mmdet-classes` (2: car, pedestrian)
head, random init with --seed and the category bias raised to 2.0 (as above), its state dict
saved as an mmdet checkpoint and converted by `motskit convert --from mmdet`; both models run
the same random 1242x375 frame: masks (count, labels, differing pixels, score difference)
compared, then timed interleaved end to end (image in, masks out: mmdet's
`inference_detector` with its test pipeline; motskit's `predict(disjoint=False)`, and the same
with the reference post-processing) and the post-processing alone on each side's network
outputs (mmdet's `predict_by_feat`; motskit's `postprocess` and its reference).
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
    """The reference post-processing (`decode_single_reference`: the spec's steps as written,
    full-frame upsampling of every kept mask), which the current code must equal."""
    return postprocess(out.cate_preds, out.kernel_preds, out.mask_feats, metas, cfg, reference=True)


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


# ---------------------------------------------------------------------------------------------
# mmdetection as the reference (optional; --mmdet DIR)

MMDET_CONFIGS = {"r18_light": "solov2-light_r18_fpn_ms-3x_coco.py", "r34_light": "solov2-light_r34_fpn_ms-3x_coco.py",
                 "r50_light": "solov2-light_r50_fpn_ms-3x_coco.py", "r50": "solov2_r50_fpn_1x_coco.py"}


def _import_mmdet(site: str):
    """mmdet 3.x from a separate folder (pip install --target SITE --no-deps ...); never a
    dependency of motskit."""
    sys.path.insert(0, str(Path(site).resolve()))
    import logging

    import mmcv
    import mmdet
    import mmengine
    from mmengine.logging import MMLogger
    from mmdet.utils import register_all_modules

    register_all_modules()
    MMLogger.get_current_instance().setLevel(logging.ERROR)
    return {"mmdet": mmdet.__version__, "mmengine": mmengine.__version__, "mmcv": mmcv.__version__,
            "path": str(Path(mmdet.__file__).parent)}


def _build_mmdet(name: str, seed: int, num_classes: int):
    """mmdet's own SOLOv2 config for `name` (its .mim copy), random init with `seed`, the
    category bias raised to 2.0 (as bench_model does: every local maximum passes the score
    threshold, the nms_pre / max_per_img worst case); its test pipeline without annotations."""
    from mmengine.config import Config
    from mmengine.dataset import Compose
    import mmdet
    from mmdet.registry import MODELS

    path = Path(mmdet.__file__).parent / ".mim" / "configs" / "solov2" / MMDET_CONFIGS[name]
    cfg = Config.fromfile(str(path))
    cfg.model.backbone.init_cfg = None  # no ImageNet download: random init
    cfg.model.mask_head.num_classes = num_classes
    torch.manual_seed(seed)
    model = MODELS.build(cfg.model)
    model.init_weights()
    model.cfg = cfg
    model.eval()
    with torch.no_grad():
        model.mask_head.conv_cls.bias.fill_(2.0)
    steps = [dict(s) for s in cfg.test_dataloader.dataset.pipeline if s["type"] != "LoadAnnotations"]
    steps[0] = dict(type="mmdet.LoadImageFromNDArray")
    return model, Compose(steps), str(path)


def _convert_with_cli(mm_model, tmp: Path, name: str):
    """Save mmdet's state dict as an mmdet checkpoint and convert it with `motskit convert --from mmdet`."""
    import subprocess

    from motskit.models.solov2.checkpoint import load_segmenter

    src, dst = tmp / f"{name}_mmdet.pth", tmp / f"{name}_motskit.pt"
    torch.save({"state_dict": mm_model.state_dict(), "meta": {"mmdet_version": "3.3.0"}}, src)
    cmd = [str(Path(sys.executable).with_name("motskit")), "convert", "--from", "mmdet", "--out", str(dst), str(src)]
    subprocess.run(cmd, check=True, capture_output=True)
    return load_segmenter(dst, "cpu").eval(), cmd


def _compare(mm_res, det) -> dict:
    """mmdet's DetDataSample vs motskit's Detections (disjoint=False): same count, labels
    (mmdet 0-based -> KITTI ids 1, 2), masks, scores."""
    pi = mm_res.pred_instances
    a = pi.masks.cpu().numpy().astype(bool)
    b = det.get_bitmaps() if len(det) else np.zeros((0, *a.shape[1:]), bool)
    out = {"masks_mmdet": int(len(a)), "masks_motskit": int(len(b))}
    if a.shape == b.shape:
        diff = a != b
        out.update(differing_pixels=int(diff.sum()), masks_with_differences=int(diff.reshape(len(a), -1).any(1).sum()),
                   labels_equal=bool(np.array_equal(pi.labels.cpu().numpy() + 1, det.classes)),
                   score_max_abs_diff=float(np.abs(pi.scores.cpu().numpy() - det.scores).max()) if len(a) else 0.0)
    out["identical_masks"] = bool(a.shape == b.shape and out.get("differing_pixels") == 0)
    return out


def _paired(t, num: str, den: str) -> dict:
    """Per-round ratios num / den (the two ran back to back in each interleaved round, so a
    load change between rounds cancels): min, median, max and all of them."""
    import statistics

    r = [a / b for a, b in zip(t.wall[num], t.wall[den])]
    return {"min": min(r), "median": statistics.median(r), "max": max(r), "rounds": r}


def bench_mmdet(name: str, args, tmp: Path) -> dict:
    """One model: mmdet vs motskit (converted from the same weights) end to end and
    post-processing alone, interleaved, 1 frame 1242x375, CPU."""
    from mmdet.apis import inference_detector

    from motskit.models.solov2.postprocess import postprocess as post

    mm, pipe, cfg_path = _build_mmdet(name, args.seed, args.mmdet_classes)
    ms, cmd = _convert_with_cli(mm, tmp, name)
    cfg = ms.config
    frame = np.random.default_rng(args.seed).integers(0, 256, (FRAME_H, FRAME_W, 3), dtype=np.uint8)
    res = {"model": name, "mmdet_config": Path(cfg_path).name, "num_classes": args.mmdet_classes,
           "convert_command": [Path(c).name if i == 0 else c for i, c in enumerate(cmd)],
           "params_M": sum(p.numel() for p in ms.parameters()) / 1e6}
    with torch.no_grad():
        mm_res = inference_detector(mm, frame, test_pipeline=pipe)
        det = ms.predict(frame, disjoint=False)[0]
        res["compare"] = _compare(mm_res, det)
        batch, metas = ms.preprocess(frame)
        ref = post(*ms(batch), metas, cfg, disjoint=False, reference=True)[0]
        res["compare_reference_post"] = {
            "identical": bool(len(ref) == len(det) and np.array_equal(ref.get_bitmaps(), det.get_bitmaps())
                              and np.array_equal(ref.scores, det.scores) and np.array_equal(ref.classes, det.classes))}

        def motskit_ref():
            b, m = ms.preprocess(frame)
            return post(*ms(b), m, cfg, disjoint=False, reference=True)

        e2e = {"mmdet": lambda: inference_detector(mm, frame, test_pipeline=pipe),
               "motskit": lambda: ms.predict(frame, disjoint=False),
               "motskit, reference post-processing": motskit_ref}
        t = H.interleaved(e2e, args.iters, args.warmup)
        _versus_mmdet(res, t, "end_to_end", "")
        res["reference_post_speedup_vs_mmdet_min"] = t.ratio("mmdet", "motskit, reference post-processing")

        # post-processing alone, on each side's own network outputs for the same frame
        data = pipe(dict(img=frame, img_id=0))
        data = mm.data_preprocessor({"inputs": [data["inputs"]], "data_samples": [data["data_samples"]]}, False)
        mm_metas = [s.metainfo for s in data["data_samples"]]
        kern, cls_, feats = mm.mask_head(mm.extract_feat(data["inputs"]))
        out = ms(batch)
        res["net_outputs_max_abs_diff"] = max(float((a - b).abs().max()) for a, b in zip(
            [*out.cate_preds, *out.kernel_preds, out.mask_feats], [*cls_, *kern, feats]))
        posts = {"mmdet": lambda: mm.mask_head.predict_by_feat(kern, list(cls_), feats, batch_img_metas=mm_metas),
                 "motskit": lambda: post(*out, metas, cfg, disjoint=False),
                 "motskit, reference": lambda: post(*out, metas, cfg, disjoint=False, reference=True)}
        t = H.interleaved(posts, args.iters, args.warmup)
        _versus_mmdet(res, t, "post", "post_")
        res["post_speedup_vs_reference_min"] = t.ratio("motskit, reference", "motskit")
    return res


def _versus_mmdet(res: dict, t, name: str, prefix: str) -> None:
    """Store a timed mmdet-vs-motskit comparison under res[name] with its load and ratios."""
    res[name] = t.summary()
    res[f"{name}_load"] = [t.load_before, t.load_after]
    res[f"{prefix}speedup_vs_mmdet_min"] = t.ratio("mmdet", "motskit")
    res[f"{prefix}speedup_vs_mmdet_median"] = t.ratio("mmdet", "motskit", "median")
    res[f"{prefix}speedup_vs_mmdet_paired"] = _paired(t, "mmdet", "motskit")


def run_mmdet(args) -> int:
    versions = _import_mmdet(args.mmdet)
    run = H.record(args, seed=args.seed, mmdet=versions)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.models:
            print(f"[mmdet vs motskit] {name} ...", file=sys.stderr, flush=True)
            rows.append(bench_mmdet(name, args, Path(tmp)))
            r = rows[-1]
            print(f"  {name}: e2e speed-up vs mmdet {r['speedup_vs_mmdet_min']:.2f}x (min), paired median "
                  f"{r['speedup_vs_mmdet_paired']['median']:.2f}x; post {r['post_speedup_vs_mmdet_min']:.2f}x; "
                  f"same masks {r['compare']['identical_masks']}", file=sys.stderr, flush=True)

    def ms_(r, part, k, q="min"):
        return r[part][k]["wall_ms"][q]

    m = run["machine"]
    print(f"SOLOv2, mmdet {versions['mmdet']} vs motskit, same weights, one {FRAME_W}x{FRAME_H} frame, ms: min / median "
          f"over {args.iters} interleaved rounds, {args.threads} thread(s), {m['cpu_model']}, load {m['load_average']}")
    print(H.table(["model", "masks", "same masks", "e2e mmdet", "e2e motskit", "speed-up (min / median / paired median)",
                   "e2e motskit, ref. post",
                   "post mmdet", "post motskit", "post speed-up"],
                  [[r["model"], r["compare"]["masks_motskit"], r["compare"]["identical_masks"],
                    f"{ms_(r, 'end_to_end', 'mmdet'):.0f} / {ms_(r, 'end_to_end', 'mmdet', 'median'):.0f}",
                    f"{ms_(r, 'end_to_end', 'motskit'):.0f} / {ms_(r, 'end_to_end', 'motskit', 'median'):.0f}",
                    f"{r['speedup_vs_mmdet_min']:.2f}x / {r['speedup_vs_mmdet_median']:.2f}x / "
                    f"{r['speedup_vs_mmdet_paired']['median']:.2f}x",
                    f"{ms_(r, 'end_to_end', 'motskit, reference post-processing'):.0f}",
                    f"{ms_(r, 'post', 'mmdet'):.0f} / {ms_(r, 'post', 'mmdet', 'median'):.0f}",
                    f"{ms_(r, 'post', 'motskit'):.0f} / {ms_(r, 'post', 'motskit', 'median'):.0f}",
                    f"{r['post_speedup_vs_mmdet_min']:.2f}x"] for r in rows]))
    for r in rows:
        print(f"{r['model']}: {r['compare']}; motskit fast vs reference post identical: "
              f"{r['compare_reference_post']['identical']}; network outputs max |diff| {r['net_outputs_max_abs_diff']:.2e}")
    if args.json:
        out = Path(args.json)
        print(f"wrote {H.write_result(out.stem, rows, run, out_dir=out.parent, extra={'frame': [FRAME_W, FRAME_H]})}")
    return 0 if all(r["compare"]["identical_masks"] and r["compare_reference_post"]["identical"] for r in rows) else 1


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
    p.add_argument("--mmdet", default=None, metavar="DIR",
                   help="run the mmdetection comparison instead, with mmdet 3.x installed in DIR (see the module help)")
    p.add_argument("--mmdet-classes", type=int, default=2, help="head classes of both models in the mmdet comparison")
    args = p.parse_args(argv)
    torch.set_num_threads(args.threads)
    if args.mmdet:
        return run_mmdet(args)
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
