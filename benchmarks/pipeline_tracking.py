"""End-to-end tracking quality on the bundled segmenter's own detections.

    .venv/bin/python benchmarks/pipeline_tracking.py [--seeds 5,6,7] [--work /tmp/motskit_pipeline_bench]

The association benchmark (benchmarks/association.py) damages real masks the way a
detector would; this one feeds the tracker what `motskit track` feeds it: the bundled
SOLOv2's detections (min score as in PipelineConfig) of long synthetic driving sequences
(`motskit synth --sequences 4 --frames 150 --size 960x288 --ego-prob 0.5 --seed S`). The
detections of each seed are computed once (cached under --work with their command), then
tracked with every tracker row, geometry only and with the bundled embedder, online (as the
pipeline runs), and scored with motskit.eval against the synthetic ground truth. Prints
one table per seed and the mean over seeds; writes JSON.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import torch

from motskit.data import kitti_mots as km
from motskit.data.classes import CAR, PEDESTRIAN
from motskit.data.synth.config import SynthConfig
from motskit.data.synth.generate import generate
from motskit.eval import evaluate
from motskit.models.pointtrack import load_embedder
from motskit.models.solov2.checkpoint import load_segmenter
from motskit.pipeline import PipelineConfig, bundled_weights
from motskit.tracking import load_tracker_config
from motskit.app.associate import associate_dir

# (row name, tracker preset, per-class overrides, with the embedder)
ROWS = [
    ("default, geometry only", "default", None, False),
    ("default + embedder", "default", None, True),
    ("paper + embedder", "paper", None, True),
    ("pointtrack + embedder", "pointtrack", None, True),
]
METRICS = ("HOTA", "AssA", "DetA", "sMOTSA", "IDS", "IDF1")


def detections(root: Path, out: Path, min_score: float) -> None:
    """One KITTI MOTS txt (with scores) per sequence: what the pipeline hands the tracker."""
    seg = load_segmenter(bundled_weights("solov2"))
    tmp = out.with_name(out.name + ".partial")
    tmp.mkdir(parents=True, exist_ok=True)
    for sd in sorted((root / "training" / "image_02").iterdir()):
        frames = {}
        for t, f in enumerate(sorted(sd.glob("*.png"))):
            d = seg.predict([cv2.imread(str(f))], min_score=min_score)[0]
            d = d.select(np.isin(d.classes, (CAR, PEDESTRIAN)) & (d.scores >= min_score))
            d.ids = (d.classes * 1000 + np.arange(1, len(d) + 1)).astype(np.int64)
            frames[t] = d
        km.write_txt(tmp / f"{sd.name}.txt", frames, with_scores=True)
        print(f"  segmented {sd.name}: {len(frames)} frames", flush=True)
    tmp.rename(out)


def prepare(work: Path, seed: int, a) -> tuple[Path, Path]:
    root, dets = work / f"synth_seed{seed}", work / f"dets_seed{seed}"
    if not root.exists():
        cfg = SynthConfig(sequences=a.sequences, frames=a.frames, width=a.width, height=a.height,
                          seed=seed, ego_prob=a.ego_prob)
        generate(root, cfg, progress=False)
    if not dets.exists():
        detections(root, dets, a.min_score)
    return root, dets


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", default="5,6,7")
    ap.add_argument("--work", default="/tmp/motskit_pipeline_bench")
    ap.add_argument("--sequences", type=int, default=4)
    ap.add_argument("--frames", type=int, default=150)
    ap.add_argument("--size", default="960x288")
    ap.add_argument("--ego-prob", type=float, default=0.5)
    ap.add_argument("--min-score", type=float, default=PipelineConfig.min_score)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--json", default="benchmarks/results/pipeline_tracking.json")
    a = ap.parse_args(argv)
    a.width, a.height = (int(v) for v in a.size.lower().split("x"))
    torch.set_num_threads(a.threads)
    work = Path(a.work)
    work.mkdir(parents=True, exist_ok=True)
    embedder = load_embedder(bundled_weights("pointtrack"))
    results: dict = {}
    t0 = time.time()
    for seed in (int(s) for s in a.seeds.split(",")):
        root, dets = prepare(work, seed, a)
        gt = {f.stem: km.read_txt(f) for f in sorted((root / "instances_txt").glob("*.txt"))}
        results[seed] = {}
        for name, preset, over, with_emb in ROWS:
            cfg = load_tracker_config(preset, over)
            out = work / f"tracks_seed{seed}" / name.replace(" ", "_").replace(",", "").replace("+", "and")
            associate_dir(dets, out, cfg, images=root / "training" / "image_02" if with_emb else None,
                          embedder=embedder if with_emb else None, progress=False, offline=False)
            res = {s: km.read_txt(out / f"{s}.txt", num_frames=gt[s].num_frames) for s in gt}
            rep = evaluate(gt, res)
            results[seed][name] = {c: pct(rep.combined[c]) for c in rep.classes}
            results[seed][name]["mean"] = pct(rep.mean)
        print(table(results[seed], f"seed {seed} ({a.sequences} x {a.frames} frames, {a.size}, ego-prob {a.ego_prob})"),
              flush=True)
    mean = {name: {c: {m: float(np.mean([results[s][name][c][m] for s in results])) for m in METRICS}
                   for c in ("car", "pedestrian", "mean")} for name, *_ in ROWS}
    print(table(mean, f"mean over seeds {a.seeds}"))
    print(f"({time.time() - t0:.0f} s)")
    if a.json:
        Path(a.json).parent.mkdir(parents=True, exist_ok=True)
        Path(a.json).write_text(json.dumps({
            "command": " ".join([Path(sys.argv[0]).name] + (argv if argv is not None else sys.argv[1:])),
            "data": f"motskit synth --sequences {a.sequences} --frames {a.frames} --size {a.size} "
                    f"--ego-prob {a.ego_prob} --seed S; bundled SOLOv2, min score {a.min_score}",
            "torch": torch.__version__, "python": platform.python_version(),
            "time_utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime()),
            "per_seed": results, "mean": mean}, indent=1))
        print(f"wrote {a.json}")
    return 0


def pct(r: dict) -> dict:
    """Metrics in percent as `motskit eval` prints them (IDS a count)."""
    return {m: float(r[m]) if m == "IDS" else 100 * float(r[m]) for m in METRICS}


def table(rows: dict, title: str) -> str:
    lines = [title, f"{'tracker':<42}{'class':<12}" + "".join(f"{m:>9}" for m in METRICS)]
    for name, per in rows.items():
        for c in ("car", "pedestrian", "mean"):
            lines.append(f"{name if c == 'car' else '':<42}{c:<12}"
                         + "".join(f"{per[c][m]:>9.0f}" if m == "IDS" else f"{per[c][m]:>9.2f}" for m in METRICS))
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    raise SystemExit(main())
