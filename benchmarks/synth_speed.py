"""Speed of the synthetic generator: one sequence at KITTI size (default 100 frames,
1242x375), split into planning, rendering, annotation (id map -> RLE lines) and PNG
writing, next to a reference in the same run: writing the same frames' PNGs alone (the I/O
floor any generator pays). Prints a table and writes JSON.

    python benchmarks/synth_speed.py [--frames 100] [--size 1242x375] [--json FILE]
    (default JSON: benchmarks/results/synth_speed.json)
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import cv2

from motskit.data.kitti_mots import format_lines
from motskit.data.synth import SequenceRun, SynthConfig, generate
from motskit.data.synth.generate import png_params
from motskit.runinfo import versions


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=100)
    ap.add_argument("--size", default="1242x375")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", default=str(Path(__file__).resolve().parent / "results" / "synth_speed.json"))
    args = ap.parse_args()
    w, h = (int(v) for v in args.size.split("x"))
    cfg = SynthConfig(width=w, height=h, frames=args.frames, sequences=1, seed=args.seed)

    t0 = time.perf_counter()
    run = SequenceRun(cfg, 0)
    t_plan = time.perf_counter() - t0
    t_render = t_annot = t_rle = 0.0
    frames = []
    n_masks = 0
    for t in range(cfg.frames):
        a = time.perf_counter()
        img, idm, heights = run.renderer.frame(t)
        b = time.perf_counter()
        final, det = run.annot(idm, heights)
        run._next += 1
        c = time.perf_counter()
        lines = format_lines(t, det)
        d = time.perf_counter()
        t_render += b - a
        t_annot += c - b
        t_rle += d - c
        n_masks += len(lines)
        frames.append((img, final))
    params = png_params(cfg)
    with tempfile.TemporaryDirectory() as tmp:
        a = time.perf_counter()
        for t, (img, final) in enumerate(frames):
            cv2.imwrite(f"{tmp}/i{t:06d}.png", img, params)
            cv2.imwrite(f"{tmp}/m{t:06d}.png", final, params)
        t_write = time.perf_counter() - a
        versions()  # the run record imports torch & co. once; keep that out of the timing
        a = time.perf_counter()
        generate(Path(tmp) / "full", cfg, progress=False)
        t_full = time.perf_counter() - a
    n = cfg.frames
    rows = [
        ("plan + background", t_plan),
        ("render", t_render),
        ("annotate (z-buffer -> ids, RLEs)", t_annot),
        ("txt lines", t_rle),
        ("PNG writing (reference: I/O floor)", t_write),
        ("generate() end to end", t_full),
    ]
    print(f"synthetic sequence {w}x{h}, {n} frames, {n_masks} masks")
    print(f"{'stage':38s} {'seconds':>8s} {'ms/frame':>9s}")
    for name, s in rows:
        print(f"{name:38s} {s:8.2f} {1000 * s / n:9.1f}")
    fps = n / t_full
    print(f"frames/s end to end: {fps:.1f}  (generation without PNG writing: "
          f"{n / (t_plan + t_render + t_annot + t_rle):.1f} frames/s)")
    load = os.getloadavg()[0]
    print(f"machine load average (1 min): {load:.1f} on {os.cpu_count()} CPUs")
    out = {"size": [w, h], "frames": n, "masks": n_masks, "seconds": dict(rows), "frames_per_s": fps,
           "load_average_1min": load, "cpus": os.cpu_count()}
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
