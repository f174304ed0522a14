"""One prepared GPU check (issue 17): CUDA tests, the paper's Table 2 latencies, a 3-minute
training run -- one command, one JSON, each part time-boxed.

On a lent CUDA machine (device tool; PyTorch 2.11 / CUDA 13 preinstalled, no network),
from the repository root, after `scripts/prepare_wheels.sh` was run here and `.whl` is carried:

    bash benchmarks/gpu_suite.sh                 # = install .whl/*.whl to /tmp/site, then:
    PYTHONPATH=src:/tmp/site python3 benchmarks/gpu_suite.py [--out $OUT]

On a CPU (CI, tests/benchmarks/test_gpu_suite.py), the same script with tiny sizes:

    .venv/bin/python benchmarks/gpu_suite.py --dry-run --out /tmp/gpu_suite_dry

Parts, in this order, each in its own subprocess with a timeout (a part that hangs or
crashes is recorded as such and the next one starts; a global budget, --budget-s, caps
the sum, so the whole command ends in time):

  env             torch / CUDA / cuDNN / NCCL versions, the device, every motskit module
                  imported on this torch (an API missing in an older torch shows here).
  tests           `pytest -m cuda tests` (the dry run: tests/test_cuda.py), junit XML parsed:
                  per-test outcome.
  latency_solov2  Table 2 layout, batch 1, one 1242x375 frame of ~30 objects at a time
                  (synthetic KITTI-like sequence): segmentation (SOLOv2 R34-light at random
                  init -- the network's cost; and the bundled trained tiny SOLOv2, whose
                  post-processing sees real detections), then point clouds, embedding
                  network and association on the frame's ground-truth masks (so they see
                  ~30 objects whatever the segmenter finds), fp32 and fp16 / bf16 autocast;
                  point clouds on the device vs the numpy per-object reference (and the
                  batched builder on the CPU) on the same masks in the same run; fp16/bf16
                  agreement with fp32 (embeddings, detections).
  latency_se      The same for Spatial Embeddings (network + clustering) + embedder + tracker,
                  if motskit.models.spatial_embeddings provides the network and clustering;
                  recorded as skipped when it does not.
  train           SOLOv2 R34-light training on synthetic 1242x375 data for 3 minutes with the
                  KINS recipe (configs/train_seg_kins.yaml, no ImageNet download): iterations
                  per second, final loss, peak memory, and what that means for the recipe's
                  36 KINS epochs.

Output: OUT/gpu_suite.json (--dry-run: gpu_suite_dry.json), {"run", "rows", "parts"}, in
the shape benchmarks/_harness.py writes; OUT/gpu_suite.log (every part's output); a summary
table on stdout. OUT: --out, else $OUT (the device tool returns that folder), else
benchmarks/results (--dry-run: a temporary folder).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
SRC = REPO / "src"
for _p in (str(HERE), str(SRC)):
    if _p not in sys.path:
        sys.path.insert(0, _p)

import _harness as H  # noqa: E402

PARTS = ("env", "tests", "latency_solov2", "latency_se", "train")

# seconds each part may take at most (GPU run / dry run); the global budget caps the sum
LIMIT_S = {"env": 60, "tests": 150, "latency_solov2": 150, "latency_se": 90, "train": 250}
LIMIT_DRY_S = {"env": 45, "tests": 60, "latency_solov2": 60, "latency_se": 45, "train": 60}
BUDGET_S = 450       # GPU: 7.5 minutes for all parts (the bound is 8 minutes)
BUDGET_DRY_S = 115   # dry run: under 2 minutes
MIN_PART_S = 20      # a part gets at least this much or is skipped

# The seed paper's Table 2 (V100, ms: mean, std). SE: network 115 + clustering 100 of 247.
PAPER_MS = {"segmentation": (68, 20), "point_clouds": (11, 10), "embedding": (5, 3), "association": (8, 7)}
PAPER_SE_MS = {"se_network": 115, "se_clustering": 100}
STAGES = ("segmentation", "point_clouds", "embedding", "association")
SE_STAGES = ("se_network", "se_clustering", "point_clouds", "embedding", "association")
MIN_SCORE = 0.4      # PipelineConfig.min_score: what the tracking pipeline asks the segmenter for
TRACK_NAME = "tracking on GT masks"
SE_NAME = "spatial_embeddings (random init; clustering on synthetic maps)"
KINS_TRAIN_IMAGES = 7474  # KINS training split (Qi et al., CVPR 2019)

# sizes of the real run and of the dry run
# (synthetic traffic: seed 1, density 5, 30% cars gave 29.2 annotated objects per frame, 23-33)
FULL = dict(width=1242, height=375, frames=30, warmup=3, density=5.0, car_fraction=0.3, synth_seed=1,
            seg_presets=("r34_light",),
            points="paper", precisions=("fp32", "fp16", "bf16"), bundled_precisions=("fp32", "fp16", "bf16"),
            agree_frames=5,
            train_preset="r34_light", train_minutes=3.0, train_sequences=12, train_frames=50,
            train_size=(1242, 375), se_size=None)
# (dry run: CPU autocast ran 20x slower than fp32 here (no bf16/fp16 units), so only bf16,
# one frame, no warm-up, the bundled segmenter in fp32 only -- the dry run checks that the
# code runs; its numbers mean nothing)
DRY = dict(width=192, height=64, frames=1, warmup=0, density=2.0, car_fraction=0.6, synth_seed=4242,
           seg_presets=("tiny",),
           points="auto", precisions=("fp32", "bf16"), bundled_precisions=("fp32",), agree_frames=1,
           train_preset="tiny", train_minutes=0.05, train_sequences=1, train_frames=4,
           train_size=(192, 64), se_size=(64, 192))


# ---------------------------------------------------------------------------------------------
# orchestration (parent process)

def _part_cmd(name: str, args, part_json: Path, seconds: float) -> list[str]:
    if name == "tests":
        # the GPU run collects the whole suite (any cuda-marked test anywhere; a test module that
        # does not import there shows as an error); the dry run only tests/test_cuda.py (CI
        # collects the rest anyway, and collecting everything costs ~15 s on a loaded 2-core CPU)
        where = ["tests/test_cuda.py"] if args.dry_run else ["tests", "--continue-on-collection-errors"]
        return [sys.executable, "-m", "pytest", "-m", "cuda", *where, "-q", "-rA",
                "-p", "no:cacheprovider", f"--junitxml={part_json.with_suffix('.xml')}"]
    cmd = [sys.executable, str(Path(__file__).resolve()), "--part", name, "--part-json", str(part_json),
           "--device", args.device, "--seconds", f"{seconds:.1f}"]
    return cmd + (["--dry-run"] if args.dry_run else [])


def _junit(xml: Path) -> dict:
    import xml.etree.ElementTree as ET

    root = ET.parse(xml).getroot()
    cases = []
    for tc in root.iter("testcase"):
        outcome = "passed"
        msg = None
        for tag in ("failure", "error", "skipped"):
            el = tc.find(tag)
            if el is not None:
                outcome = {"failure": "failed", "error": "error", "skipped": "skipped"}[tag]
                msg = (el.get("message") or "")[:300]
        cases.append({"test": tc.get("name"), "outcome": outcome, "seconds": float(tc.get("time") or 0),
                      **({"message": msg} if msg else {})})
    counts = {k: sum(c["outcome"] == k for c in cases) for k in ("passed", "failed", "error", "skipped")}
    return {"counts": counts, "cases": cases}


def _run_part(name: str, args, tmp: Path, timeout: float, log) -> dict:
    part_json = tmp / f"{name}.json"
    cmd = _part_cmd(name, args, part_json, timeout)
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(SRC), *filter(None, [env.get("PYTHONPATH")])])
    env["PYTHONUNBUFFERED"] = "1"
    if args.dry_run:  # one thread: on a loaded 2-core CPU, 2 OpenMP threads ran 30x slower than 1
        env["OMP_NUM_THREADS"] = "1"
    log.write(f"\n===== part {name}: {' '.join(cmd)} (timeout {timeout:.0f} s)\n")
    log.flush()
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, cwd=REPO, env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    status = None
    try:
        rc = proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        status, rc = "timeout", None
        for sig in (signal.SIGTERM, signal.SIGKILL):  # the whole process group (pytest's and torchrun's children)
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, sig)
            try:
                proc.wait(timeout=10)
                break
            except subprocess.TimeoutExpired:
                continue
    seconds = time.perf_counter() - t0
    log.write(f"===== part {name}: rc {rc}, {seconds:.1f} s\n")
    log.flush()
    out: dict = {"part": name, "seconds": round(seconds, 2), "timeout_s": round(timeout, 1), "returncode": rc}
    if name == "tests":
        xml = part_json.with_suffix(".xml")
        if xml.exists():
            out["result"] = _junit(xml)
        if status is None:
            c = out.get("result", {}).get("counts", {})
            # pytest: 0 all passed, 5 nothing collected (all deselected) -- both are failures here
            # only if nothing ran at all; skips are fine (no CUDA, or no SE module)
            status = "ok" if rc == 0 else "failed"
            if rc == 0 and args.device.startswith("cuda") and c.get("passed", 0) == 0:
                status = "failed"
    else:
        if part_json.exists():
            doc = json.loads(part_json.read_text())
            out["result"] = doc.get("result")
            part_status = doc.get("status")
            if status is None:
                status = part_status if rc == 0 else "failed"
            if doc.get("error"):
                out["error"] = doc["error"]
        elif status is None:
            status = "failed"
    out["status"] = status
    if status in ("failed", "timeout"):
        out.setdefault("error", f"{status}: rc {rc}; see the log")
    return out


def _log_tail(path: Path, n: int = 2500) -> str:
    try:
        return path.read_text(errors="replace")[-n:]
    except OSError:
        return ""


def orchestrate(args) -> int:
    limits = LIMIT_DRY_S if args.dry_run else LIMIT_S
    budget = args.budget_s if args.budget_s is not None else (BUDGET_DRY_S if args.dry_run else BUDGET_S)
    out_dir = Path(args.out) if args.out else (Path(os.environ["OUT"]) if os.environ.get("OUT") else
                                                (Path(tempfile.gettempdir()) / "motskit_gpu_suite_dry"
                                                 if args.dry_run else H.RESULTS))
    out_dir.mkdir(parents=True, exist_ok=True)
    name = "gpu_suite_dry" if args.dry_run else "gpu_suite"
    run = H.record(args, seed=0, git_commit_given=args.commit or os.environ.get("MOTSKIT_COMMIT"),
                   budget_s=budget, part_limits_s=limits)
    parts = [p for p in PARTS if p in args.parts.split(",")]
    t_start = time.perf_counter()
    results = []
    log_path = out_dir / f"{name}.log"
    with tempfile.TemporaryDirectory(prefix="gpu_suite_") as tmp, open(log_path, "w") as log:
        for p in parts:
            left = budget - (time.perf_counter() - t_start)
            timeout = min(limits[p], left)
            if timeout < MIN_PART_S:
                r = {"part": p, "status": "skipped", "reason": f"budget spent ({left:.0f} s left of {budget} s)"}
            else:
                print(f"[gpu_suite] {p}: up to {timeout:.0f} s ...", flush=True)
                r = _run_part(p, args, Path(tmp), timeout, log)
            results.append(r)
            print(f"[gpu_suite] {p}: {r['status']} ({r.get('seconds', 0):.1f} s)"
                  + (f" -- {r.get('reason') or r.get('error')}" if r["status"] not in ("ok",) else ""), flush=True)
            if r["status"] in ("failed", "timeout"):
                log.flush()
                print(_log_tail(log_path, 1500), flush=True)
    rows = [row for r in results for row in (r.get("result") or {}).get("rows", [])]
    parts_doc = {r["part"]: r for r in results}
    for r in parts_doc.values():  # rows are listed once, at the top level
        if isinstance(r.get("result"), dict):
            r["result"] = {k: v for k, v in r["result"].items() if k != "rows"}
    path = H.write_result(name, rows, run, extra={"dry_run": args.dry_run, "device": args.device,
                                                   "parts": parts_doc}, out_dir=out_dir)
    print(summary(results, rows, args))
    print(f"[gpu_suite] wrote {path} and {log_path} ({time.perf_counter() - t_start:.1f} s)")
    bad = [r["part"] for r in results if r["status"] in ("failed", "timeout")]
    return 1 if bad else 0


# ---------------------------------------------------------------------------------------------
# summary table

def _fmt(v, d=1):
    return "-" if v is None else f"{v:.{d}f}"


def summary(results, rows, args) -> str:
    lines = ["", f"gpu_suite summary ({'DRY RUN, tiny sizes, ' if args.dry_run else ''}device {args.device})"]
    lines.append(H.table(["part", "status", "seconds", "note"],
                         [[r["part"], r["status"], r.get("seconds"), _note(r)] for r in results], digits=1))
    lat = [r for r in rows if r.get("kind") == "stage"]
    track = [r for r in lat if r["segmenter"] == TRACK_NAME]
    paper = {**{k: v[0] for k, v in PAPER_MS.items()}, **PAPER_SE_MS}
    for seg in dict.fromkeys(r["segmenter"] for r in lat if r["segmenter"] != TRACK_NAME):
        sub = [r for r in lat if r["segmenter"] == seg] + track   # Table 2: segmenter + the tracking stages
        precs = list(dict.fromkeys(r["precision"] for r in sub))
        stages = list(dict.fromkeys(r["stage"] for r in sub))
        body = []
        tot = {p: 0.0 for p in precs}
        for st in stages:
            cells = []
            for p in precs:
                m = next((r for r in sub if r["stage"] == st and r["precision"] == p), None)
                cells.append(None if m is None else m["mean_ms"])
                if m is not None:
                    tot[p] += m["mean_ms"]
            body.append([st, paper.get(st), *cells])
        # overall only where every stage was measured in that precision
        full = {p: all(any(r["stage"] == st and r["precision"] == p for r in sub) for st in stages) for p in precs}
        trk = ("point_clouds", "embedding", "association")
        tsum = {p: sum(r["mean_ms"] for r in track if r["precision"] == p and r["stage"] in trk) for p in precs}
        tfull = {p: all(any(r["stage"] == st and r["precision"] == p for r in track) for st in trk) for p in precs}
        body.append(["tracking (3 stages)", 24, *[tsum[p] if tfull[p] else None for p in precs]])
        body.append(["overall", 247 if "se_network" in stages else 92, *[tot[p] if full[p] else None for p in precs]])
        objs = next((r.get("objects_mean") for r in sub if r.get("objects_mean") is not None), None)
        lines += ["", f"Table 2 layout, {seg} + embedder + tracker, batch 1, mean ms per frame "
                      f"({objs and round(objs, 1)} objects/frame; tracking stages on the GT masks):",
                  H.table(["stage", "paper V100", *precs], body, digits=2)]
    pcs = [r for r in rows if r.get("kind") in ("point_clouds", "clustering")]
    if pcs:
        lines += ["", "point clouds (same masks) and SE clustering reference (same maps), ms per frame:",
                  H.table(["what", "builder", "mean ms", "median ms", "n", "points"],
                          [[r["kind"], r["builder"], r["mean_ms"], r["median_ms"], r["n"], r.get("points")]
                           for r in pcs], digits=2)]
    tr = [r for r in rows if r.get("kind") == "train"]
    if tr:
        t = tr[0]
        lines += ["", "training: " + ", ".join(f"{k} {t[k]}" for k in
                                                 ("preset", "iterations", "seconds", "iters_per_s", "steady_iters_per_s",
                                                  "final_loss", "peak_mem_gib", "kins_36_epochs_hours") if k in t)]
    return "\n".join(lines)


def _note(r) -> str:
    res = r.get("result") or {}
    if r["part"] == "tests" and "counts" in res:
        return ", ".join(f"{k} {v}" for k, v in res["counts"].items() if v)
    if r["part"] == "env" and res:
        return f"torch {res.get('torch')}, {res.get('cuda_device') or 'no CUDA'}, import errors {len(res.get('import_errors', {}))}"
    if r.get("reason"):
        return str(r["reason"])[:100]
    if r.get("error"):
        return str(r["error"]).splitlines()[-1][:100] if str(r["error"]).strip() else ""
    return ""


# ---------------------------------------------------------------------------------------------
# parts (each runs in its own process: `--part NAME --part-json PATH`)

_T0 = time.perf_counter()


def say(msg: str) -> None:
    """Progress line of a part (goes to the log), with the seconds since the part started."""
    print(f"[{time.perf_counter() - _T0:7.1f} s] {msg}", flush=True)


class PartWriter:
    """The part's JSON, rewritten after every step, so a part killed at its timeout still
    leaves what it measured."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self.doc = {"status": "running", "result": {"rows": []}}
        self.flush()

    @property
    def result(self) -> dict:
        return self.doc["result"]

    def add(self, *rows: dict) -> None:
        self.result["rows"].extend(rows)
        self.flush()

    def flush(self) -> None:
        tmp = self.path.with_name(self.path.name + ".tmp")
        tmp.write_text(json.dumps(H._clean(self.doc), indent=1))
        os.replace(tmp, self.path)

    def finish(self, status: str, error: str | None = None) -> None:
        self.doc["status"] = status
        if error:
            self.doc["error"] = error
        self.flush()


def _sizes(dry: bool) -> dict:
    return DRY if dry else FULL


def _device(args):
    import torch

    dev = torch.device(args.device)
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise RuntimeError("--device cuda but torch.cuda.is_available() is False")
    return dev


def _autocast(dev, precision: str):
    import torch

    if precision == "fp32":
        return contextlib.nullcontext()
    return torch.autocast(dev.type, dtype={"fp16": torch.float16, "bf16": torch.bfloat16}[precision])


def _sync(dev) -> None:
    import torch

    if dev.type == "cuda":
        torch.cuda.synchronize(dev)


def _nccl_version():
    import torch

    try:
        v = torch.cuda.nccl.version()
    except Exception as e:  # noqa: BLE001 - a build without NCCL
        return f"unavailable ({type(e).__name__})"
    return ".".join(map(str, v)) if isinstance(v, (tuple, list)) else str(v)


def part_env(args, w: PartWriter) -> None:
    import importlib
    import pkgutil

    import torch

    import motskit
    from motskit.runinfo import versions

    r = w.result
    r.update({"torch": torch.__version__, "python": sys.version.split()[0], "cuda_available": torch.cuda.is_available(),
              "torch_cuda": torch.version.cuda, "cudnn": torch.backends.cudnn.version(),
              "versions": versions(), "torch_threads": torch.get_num_threads(), "cpus": os.cpu_count()})
    if torch.cuda.is_available():
        p = torch.cuda.get_device_properties(0)
        r.update({"cuda_device": p.name, "capability": list(torch.cuda.get_device_capability(0)),
                  "gpu_memory_gib": round(p.total_memory / 2**30, 1), "multiprocessors": p.multi_processor_count,
                  "nccl": _nccl_version(),
                  "tf32_matmul": torch.backends.cuda.matmul.allow_tf32, "tf32_cudnn": torch.backends.cudnn.allow_tf32})
        a = torch.randn(2048, 2048, device="cuda")
        torch.cuda.synchronize()
        t0 = time.perf_counter()
        for _ in range(10):
            a @ a
        torch.cuda.synchronize()
        r["fp32_matmul_tflops"] = round(10 * 2 * 2048**3 / (time.perf_counter() - t0) / 1e12, 1)
        with contextlib.suppress(OSError, subprocess.SubprocessError):
            r["nvidia_smi"] = subprocess.run(
                ["nvidia-smi", "--query-gpu=name,driver_version,memory.total,clocks.max.sm", "--format=csv,noheader"],
                capture_output=True, text=True, timeout=20).stdout.strip()
    w.flush()
    errors = {}
    names = []
    for m in pkgutil.walk_packages(motskit.__path__, "motskit."):
        names.append(m.name)
        try:
            importlib.import_module(m.name)
        except Exception as e:  # noqa: BLE001 - every failure is the finding
            errors[m.name] = f"{type(e).__name__}: {e}"[:300]
    r["modules_imported"] = len(names) - len(errors)
    r["import_errors"] = errors
    r["spatial_embeddings"] = _se_api() is not None
    w.finish("ok" if not errors else "failed", f"modules failing to import: {sorted(errors)}" if errors else None)


def _synth_frames(sz: dict, frames: int):
    """A synthetic KITTI-like sequence: (images, ground-truth Detections without the ignore
    class, with bitmaps decoded) -- decoded here, outside every timer, since a segmenter
    hands over bitmaps."""
    from motskit.data import kitti_mots as km
    from motskit.data.classes import IGNORE
    from motskit.data.synth import SynthConfig, generate

    with tempfile.TemporaryDirectory() as tmp:
        generate(tmp, SynthConfig(width=sz["width"], height=sz["height"], frames=frames, sequences=1,
                                  seed=sz["synth_seed"], density=sz["density"], car_fraction=sz["car_fraction"]),
                 progress=False, overwrite=True)
        layout = km.KittiMOTSLayout(tmp)
        images = [layout.read_image("0000", t) for t in range(frames)]
        gt = layout.load_gt("0000")
    dets = []
    for t in range(frames):
        d = gt.frame(t)
        d = d.select(d.classes != IGNORE)
        d.get_bitmaps()
        dets.append(d)
    return images, dets


def _embedder(dev, points: str):
    from motskit import config as cfgmod
    from motskit.models.pointtrack import load_embedder
    from motskit.models.pointtrack.config import PointCloudConfig
    from motskit.pipeline import bundled_weights

    emb = load_embedder(bundled_weights("pointtrack"), device=dev, points="auto")
    if points == "paper":  # the paper's 1000 + 500 points (the network takes any count)
        emb.points = cfgmod.from_dict(PointCloudConfig, {**cfgmod.to_dict(emb.points), "n_fg": 1000, "n_env": 500})
    return emb


def _stage_rows(timer, segmenter: str, precision: str, objects: list[int], stages, extra=None) -> list[dict]:
    import numpy as np

    rows = []
    paper = {**{k: v[0] for k, v in PAPER_MS.items()}, **PAPER_SE_MS}
    for st in stages:
        v = np.asarray(timer.times.get(st, [])) * 1000
        if not len(v):
            continue
        rows.append({"kind": "stage", "segmenter": segmenter, "precision": precision, "stage": st,
                     "mean_ms": float(v.mean()), "std_ms": float(v.std()), "median_ms": float(np.median(v)),
                     "min_ms": float(v.min()), "n": int(len(v)), "paper_v100_ms": paper.get(st),
                     "objects_mean": float(np.mean(objects)) if objects else None, **(extra or {})})
    return rows


def _tracking_stages(timer, embedder, tracker, img, det, dev, precision):
    """point clouds -> embedding -> association of one frame, timed as MOTSPipeline.step does."""
    from motskit.pipeline import tracking_stages

    with _autocast(dev, precision):  # the tracker is numpy: autocast does not touch it
        return tracking_stages(timer, timer.start(), embedder, tracker, img, det)[1]


def part_latency_solov2(args, w: PartWriter) -> None:
    import numpy as np
    import torch

    from motskit.models.pointtrack.pointcloud import build_point_clouds
    from motskit.models.pointtrack.pointcloud_ref import point_clouds_ref
    from motskit.models.solov2 import SOLOv2, load_segmenter, preset
    from motskit.pipeline import StageTimer, bundled_weights
    from motskit.tracking import Tracker, load_tracker_config

    sz = _sizes(args.dry_run)
    dev = _device(args)
    torch.backends.cudnn.benchmark = False
    n = sz["frames"] + sz["warmup"]
    say("imports done; generating frames")
    images, dets = _synth_frames(sz, n)
    say(f"{n} frames generated")
    objects = [len(d) for d in dets[sz["warmup"]:]]
    w.result.update({"frame": [sz["height"], sz["width"]], "frames_timed": sz["frames"], "warmup_frames": sz["warmup"],
                     "objects_mean": float(np.mean(objects)), "objects_max": int(max(objects)),
                     "min_score": MIN_SCORE, "tf32_cudnn": torch.backends.cudnn.allow_tf32 if dev.type == "cuda" else None})
    segmenters = {}
    for p in sz["seg_presets"]:
        torch.manual_seed(0)
        cfg = preset(p) if not args.dry_run else preset(p, test_scale=(sz["width"], sz["height"]))
        segmenters[f"solov2_{p} (random init)"] = SOLOv2(cfg).to(dev).eval()
    # the bundled checkpoint tests at 960x288 (grids x1.5); the dry run's frames are tiny: test at their size
    over = {"test_scale": [sz["width"], sz["height"]]} if args.dry_run else None
    segmenters["solov2_tiny_synth (bundled, trained)"] = load_segmenter(bundled_weights("solov2"), device=dev,
                                                                        config_overrides=over)
    w.flush()
    emb = _embedder(dev, sz["points"])
    w.result["points"] = [emb.points.n_fg, emb.points.n_env]
    errors = []
    # segmentation: each segmenter x precision, warm-up frames untimed
    det_counts = {}
    trained = "solov2_tiny_synth (bundled, trained)"
    for name, seg in segmenters.items():
        for prec in (sz["bundled_precisions"] if name == trained else sz["precisions"]):
            try:
                timer = StageTimer(str(dev))
                counts = []
                with torch.inference_mode(), _autocast(dev, prec):
                    for t, img in enumerate(images):
                        t0 = timer.start()
                        d = seg.predict([img], min_score=MIN_SCORE)[0]
                        if t >= sz["warmup"]:
                            timer.stop("segmentation", t0)
                            counts.append(len(d))
                det_counts[(name, prec)] = counts
                say(f"segmentation {name} {prec}: {np.mean(timer.times['segmentation']) * 1000:.1f} ms")
                w.add(*_stage_rows(timer, name, prec, objects, ["segmentation"],
                                   {"detections_mean": float(np.mean(counts))}))
            except Exception as e:  # noqa: BLE001 - recorded; the other precisions still run
                errors.append(f"{name} {prec}: {type(e).__name__}: {e}"[:400])
    # detections agreement of the trained segmenter: fp16/bf16 vs fp32 on the first frames
    if sz["agree_frames"]:
        w.result["detection_agreement"] = _detection_agreement(segmenters[trained], images[:sz["agree_frames"]], dev,
                                                               sz["bundled_precisions"])
        w.flush()
    say("detection agreement done")
    # tracking stages on the ground-truth masks, per precision; point clouds compared (fp32 pass)
    pc_ms = {"torch_" + dev.type: [], "numpy_reference": [], **({"torch_cpu": []} if dev.type == "cuda" else {})}
    agree = {}
    for prec in sz["precisions"]:
        try:
            timer = StageTimer(str(dev))
            tracker = Tracker(load_tracker_config("default"))
            emb.reset(0)
            diffs = []
            with torch.inference_mode():
                for t, (img, det) in enumerate(zip(images, dets)):
                    if len(det) == 0:
                        continue
                    if t < sz["warmup"]:  # warm-up through the same path, untimed
                        _tracking_stages(StageTimer(str(dev)), emb, Tracker(load_tracker_config("default")),
                                         img, det.select(np.arange(len(det))), dev, prec)
                        continue
                    clouds = _tracking_stages(timer, emb, tracker, img, det, dev, prec)
                    if prec != "fp32" and t < sz["warmup"] + sz["agree_frames"]:
                        e32 = emb.embed_clouds(clouds)
                        diffs.append((np.abs(det.embeddings - e32).max(),
                                      float((np.sum(det.embeddings * e32, 1) / np.maximum(
                                          np.linalg.norm(det.embeddings, axis=1) * np.linalg.norm(e32, axis=1), 1e-12)).min())))
                    if prec == "fp32":
                        bm = det.get_bitmaps()
                        r0 = time.perf_counter()
                        point_clouds_ref(img, bm, det.classes, emb.points, rng=np.random.default_rng(t))
                        pc_ms["numpy_reference"].append(time.perf_counter() - r0)
                        pc_ms["torch_" + dev.type].append(timer.times["point_clouds"][-1])
                        if dev.type == "cuda":
                            g = torch.Generator().manual_seed(t)
                            r0 = time.perf_counter()
                            build_point_clouds(torch.from_numpy(img), torch.from_numpy(bm), torch.from_numpy(det.classes),
                                               emb.points, g)
                            pc_ms["torch_cpu"].append(time.perf_counter() - r0)
            w.add(*_stage_rows(timer, TRACK_NAME, prec, objects, ["point_clouds", "embedding", "association"],
                               {"points": [emb.points.n_fg, emb.points.n_env]}))
            say(f"tracking stages {prec} done")
            if diffs:
                agree[prec] = {"embedding_max_abs_diff": float(max(d[0] for d in diffs)),
                               "embedding_min_cosine": float(min(d[1] for d in diffs)), "frames": len(diffs)}
        except Exception as e:  # noqa: BLE001
            errors.append(f"tracking {prec}: {type(e).__name__}: {e}"[:400])
    w.result["embedding_agreement_vs_fp32"] = agree
    for b, v in pc_ms.items():
        if v:
            a = np.asarray(v) * 1000
            w.add({"kind": "point_clouds", "builder": b, "mean_ms": float(a.mean()), "median_ms": float(np.median(a)),
                   "min_ms": float(a.min()), "n": len(a), "points": f"{emb.points.n_fg}+{emb.points.n_env}",
                   "objects_mean": float(np.mean(objects))})
    if pc_ms["numpy_reference"] and pc_ms["torch_" + dev.type]:
        w.result["point_clouds_speedup_vs_numpy"] = float(np.median(pc_ms["numpy_reference"]) /
                                                           np.median(pc_ms["torch_" + dev.type]))
    if dev.type == "cuda":
        w.result["peak_gpu_mem_gib"] = round(torch.cuda.max_memory_allocated() / 2**30, 3)
    w.finish("ok" if not errors else "failed", "; ".join(errors) or None)


def _detection_agreement(seg, images, dev, precisions) -> dict:
    """Per precision: detections per frame and, matched greedily to the fp32 ones of the same
    class by mask IoU, the share with IoU >= 0.9 and the largest score difference."""
    import numpy as np
    import torch

    ref = None
    out = {}
    for prec in precisions:
        with torch.inference_mode(), _autocast(dev, prec):
            ds = [seg.predict([im], min_score=MIN_SCORE)[0] for im in images]
        if prec == "fp32":
            ref = ds
            out[prec] = {"detections": [len(d) for d in ds]}
            continue
        matched, total, dscore = 0, 0, 0.0
        for a, b in zip(ref, ds):
            total += len(a)
            if len(a) == 0 or len(b) == 0:
                continue
            ma = a.get_bitmaps().reshape(len(a), -1).astype(np.float32)
            mb = b.get_bitmaps().reshape(len(b), -1).astype(np.float32)
            inter = ma @ mb.T
            iou = inter / np.maximum(ma.sum(1)[:, None] + mb.sum(1)[None] - inter, 1)
            iou[a.classes[:, None] != b.classes[None, :]] = 0
            used = set()
            for i in np.argsort(-a.scores):
                j = int(np.argmax(np.where([k in used for k in range(len(b))], -1, iou[i])))
                if iou[i, j] >= 0.9 and j not in used:
                    used.add(j)
                    matched += 1
                    dscore = max(dscore, abs(float(a.scores[i]) - float(b.scores[j])))
        out[prec] = {"detections": [len(d) for d in ds], "matched_iou90_of_fp32": f"{matched}/{total}",
                     "max_score_diff": dscore}
    return out


def _se_api():
    """The Spatial Embeddings pieces this suite times (a dict), or None when
    motskit.models.spatial_embeddings does not provide them."""
    import importlib.util

    try:
        if importlib.util.find_spec("motskit.models.spatial_embeddings") is None:
            return None
        from motskit.models.spatial_embeddings.cluster_ref import cluster_reference
        from motskit.models.spatial_embeddings.config import SEConfig
        from motskit.models.spatial_embeddings.segmenter import SESegmenter, build_network, instances_to_detections
        from motskit.models.spatial_embeddings.synthetic import synthetic_prediction
    except ImportError:
        return None
    return {"SEConfig": SEConfig, "SESegmenter": SESegmenter, "build_network": build_network,
            "instances_to_detections": instances_to_detections, "synthetic_prediction": synthetic_prediction,
            "cluster_reference": cluster_reference}




def part_latency_se(args, w: PartWriter) -> None:
    """SE network on the frames (random init: the network's cost does not depend on the
    weights), clustering on synthetic trained-like raw maps with ~30 objects (a random
    network's seed map would make the clustering cost meaningless), in the precision the
    network's output has under each autocast; the reference greedy loop on the same maps."""
    api = _se_api()
    if api is None:
        w.result["reason"] = "motskit.models.spatial_embeddings (segmenter, clustering, synthetic maps) not present"
        w.finish("skipped")
        return
    import numpy as np
    import torch

    from motskit.pipeline import StageTimer

    sz = _sizes(args.dry_run)
    dev = _device(args)
    n = sz["frames"] + sz["warmup"]
    images, dets = _synth_frames(sz, n)
    objects = [len(d) for d in dets[sz["warmup"]:]]
    cfg = api["SEConfig"]() if not args.dry_run else api["SEConfig"](pad_to=None, min_pixel=20)
    torch.manual_seed(0)
    seg = api["SESegmenter"](api["build_network"](cfg), cfg, dev)
    n_obj = 30 if not args.dry_run else 3
    maps = [api["synthetic_prediction"](sz["height"], sz["width"], n_objects=n_obj, seed=s).to(dev)
            for s in range(min(5, n))]
    w.result.update({"config": {"pad_to": cfg.pad_to, "threshold": cfg.threshold, "min_pixel": cfg.min_pixel},
                     "synthetic_maps": len(maps), "synthetic_objects": n_obj, "objects_mean": float(np.mean(objects))})
    errors = []
    found = {}
    for prec in sz["precisions"]:
        try:
            timer = StageTimer(str(dev))
            counts = []
            with torch.inference_mode():
                for t, img in enumerate(images):
                    tm = timer if t >= sz["warmup"] else StageTimer(str(dev))  # warm-up frames: untimed
                    with _autocast(dev, prec):
                        t0 = tm.start()
                        raw = seg.raw([img])[0]
                        tm.stop("se_network", t0)
                    # the map in the dtype this precision's network hands over (cluster() casts to fp32)
                    m = maps[t % len(maps)].to(raw.dtype)
                    t1 = tm.start()
                    d = api["instances_to_detections"](seg.cluster(m), seg.classes, MIN_SCORE)
                    tm.stop("se_clustering", t1)
                    if t >= sz["warmup"]:
                        counts.append(len(d))
            found[prec] = counts
            w.add(*_stage_rows(timer, SE_NAME, prec, objects, ["se_network", "se_clustering"],
                               {"instances_mean": float(np.mean(counts)), "raw_dtype": str(raw.dtype)}))
            say(f"SE {prec} done")
        except Exception as e:  # noqa: BLE001
            errors.append(f"SE {prec}: {type(e).__name__}: {e}"[:400])
    if "fp32" in found:
        w.result["instances_vs_fp32"] = {p: {"equal_counts": c == found["fp32"], "counts": c[:10]}
                                         for p, c in found.items()}
    # the reference's greedy loop (one host sync per candidate seed), fp32, on the same maps
    try:
        ref = []
        for m in maps:
            _sync(dev)
            r0 = time.perf_counter()
            api["cluster_reference"](m, cfg.n_sigma, cfg.threshold, cfg.min_pixel)
            _sync(dev)
            ref.append(time.perf_counter() - r0)
        a = np.asarray(ref[1:] or ref) * 1000
        w.add({"kind": "clustering", "builder": "cluster_reference (greedy, one sync per seed)", "device": str(dev),
               "mean_ms": float(a.mean()), "median_ms": float(np.median(a)), "n": len(a)})
    except Exception as e:  # noqa: BLE001
        errors.append(f"cluster_reference: {type(e).__name__}: {e}"[:400])
    if dev.type == "cuda":
        w.result["peak_gpu_mem_gib"] = round(torch.cuda.max_memory_allocated() / 2**30, 3)
    w.finish("ok" if not errors else "failed", "; ".join(errors) or None)


def part_train(args, w: PartWriter) -> None:
    import csv
    import dataclasses

    import torch

    from motskit.config import load
    from motskit.data.synth import SynthConfig, generate
    from motskit.models.solov2.train import TrainSegConfig, train
    from motskit.models.solov2.transforms import AugmentConfig

    sz = _sizes(args.dry_run)
    dev = _device(args)
    t_setup = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="gpu_suite_train_") as tmp:
        data = Path(tmp) / "synth"
        generate(data, SynthConfig(width=sz["train_size"][0], height=sz["train_size"][1], frames=sz["train_frames"],
                                   sequences=sz["train_sequences"], seed=7, density=1.5),
                 progress=False, workers=max(1, min(8, (os.cpu_count() or 1) // 2)) if not args.dry_run else 1)
        cfg = load(TrainSegConfig, str(REPO / "configs" / "train_seg_kins.yaml"))
        # the KINS recipe on synthetic frames: no ImageNet download (no network there), all sequences,
        # stop after the time budget (what is left of the part's, at most train_minutes)
        setup = time.perf_counter() - t_setup
        minutes = min(sz["train_minutes"], max(0.05, (args.seconds - setup - 40) / 60))
        over = dict(model_preset=sz["train_preset"], model={**cfg.model, "pretrained_backbone": False},
                    train_split=None, epochs=10000, max_minutes=minutes, log_every=20 if not args.dry_run else 1,
                    num_workers=cfg.num_workers if not args.dry_run else 0)
        if args.dry_run:
            over["augment"] = AugmentConfig(short_sizes=(64,), max_long=192)
        cfg = dataclasses.replace(cfg, **over)
        w.result.update({"recipe": "configs/train_seg_kins.yaml", "overrides": {k: str(v) for k, v in over.items()},
                         "data": f"{sz['train_sequences']}x{sz['train_frames']} synthetic frames "
                                 f"{sz['train_size'][0]}x{sz['train_size'][1]}", "setup_s": round(setup, 1),
                         "max_minutes": round(minutes, 3)})
        w.flush()
        if dev.type == "cuda":
            torch.cuda.reset_peak_memory_stats()
        res = train(cfg, data, Path(tmp) / "run", device=dev, progress=False)
        rows = list(csv.DictReader(open(Path(tmp) / "run" / "metrics.csv")))
    it, sec = int(res["iterations"]), float(res["seconds"])
    row = {"kind": "train", "preset": sz["train_preset"], "device": str(dev), "amp": bool(cfg.amp and dev.type == "cuda"),
           "batch_size": cfg.batch_size, "num_workers": cfg.num_workers, "iterations": it, "seconds": round(sec, 1),
           "iters_per_s": round(it / sec, 3) if sec > 0 else None,
           "final_loss": float(res["last"]["loss"]) if res.get("last") else None,
           "first_logged_loss": float(rows[0]["loss"]) if rows else None}
    if len(rows) >= 3:  # steady state: from the first logged row on (cuDNN / allocator warm-up excluded)
        a, b = rows[0], rows[-1]
        di, ds = int(b["iteration"]) - int(a["iteration"]), float(b["seconds"]) - float(a["seconds"])
        row["steady_iters_per_s"] = round(di / ds, 3) if ds > 0 else None
    if dev.type == "cuda":
        row["peak_mem_gib"] = round(torch.cuda.max_memory_allocated() / 2**30, 2)
    rate = row.get("steady_iters_per_s") or row["iters_per_s"]
    if rate:
        kins_iters = 36 * (KINS_TRAIN_IMAGES // cfg.batch_size)
        row["kins_36_epochs_iterations"] = kins_iters
        row["kins_36_epochs_hours"] = round(kins_iters / rate / 3600, 2)
    w.add(row)
    w.finish("ok")


PART_FN = {"env": part_env, "latency_solov2": part_latency_solov2, "latency_se": part_latency_se, "train": part_train}


def run_part(args) -> int:
    import traceback

    w = PartWriter(Path(args.part_json))
    if args.dry_run:
        import torch

        torch.set_num_threads(1)
    try:
        PART_FN[args.part](args, w)
    except Exception as e:  # noqa: BLE001 - the part's failure is recorded, the suite goes on
        traceback.print_exc()
        w.finish("failed", f"{type(e).__name__}: {e}\n{traceback.format_exc()[-1500:]}")
        return 1
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dry-run", action="store_true", help="CPU, tiny sizes, under 2 minutes")
    ap.add_argument("--out", default=None, help="output folder (default: $OUT, else benchmarks/results)")
    ap.add_argument("--device", default=None, help="default: cuda (cpu with --dry-run)")
    ap.add_argument("--parts", default=",".join(PARTS), help=f"comma-separated subset of {','.join(PARTS)}")
    ap.add_argument("--budget-s", type=float, default=None, help="seconds for all parts together")
    ap.add_argument("--commit", default=None, help="git commit to record (the device copy has no .git)")
    ap.add_argument("--part", choices=list(PART_FN), help=argparse.SUPPRESS)
    ap.add_argument("--part-json", help=argparse.SUPPRESS)
    ap.add_argument("--seconds", type=float, default=60.0, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.device is None:
        args.device = "cpu" if args.dry_run else "cuda"
    if args.part:
        return run_part(args)
    unknown = set(args.parts.split(",")) - set(PARTS)
    if unknown:
        ap.error(f"unknown parts {sorted(unknown)}; known: {list(PARTS)}")
    return orchestrate(args)


if __name__ == "__main__":
    sys.exit(main())
