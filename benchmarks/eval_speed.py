"""Evaluation speed: motskit's in-memory KITTI MOTS metrics vs TrackEval 1.3.0, same files.

Generates (or reuses with --data) 3,000 frames x ~20 masks at 1242x375: 6 sequences of 500
frames of moving, mutually occluding ellipses with ignore regions (GT), and a perturbed
tracker output (jittered masks, misses, id switches, class swaps, FPs, some inside ignore
regions). Times, in one process, motskit (reading and validating the txt files + evaluate)
and TrackEval (its file-based KittiMOTS evaluation with HOTA, CLEAR, Identity), checks that
every number agrees, prints a table, writes JSON and a run record.

    python benchmarks/eval_speed.py [--out DIR] [--data DIR] [--repeats N]

The last line reads `eval seconds: motskit <s> trackeval <s>` (wall clock, best of repeats).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]


def _load(path: Path, name: str):
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def generate(data: Path, seed: int, sequences: int, frames: int) -> dict[str, int]:
    gen = _load(REPO / "tests" / "eval" / "mots_gen.py", "mots_gen")
    marker = data / "lengths.json"
    cfg = {"seed": seed, "sequences": sequences, "frames": frames, "size": [375, 1242]}
    if marker.exists() and json.loads(marker.read_text()).get("config") == cfg:
        return json.loads(marker.read_text())["lengths"]
    from tqdm import tqdm

    rng = np.random.default_rng(seed)
    seqs = {}
    for s in tqdm(range(sequences), desc="generating", unit="seq"):
        seqs[f"{s:04d}"] = gen.generate_sequence(rng, frames, 375, 1242, n_objects=75, n_ignore=2,
                                                 fp_rate=1.0, density=0.8)
    gen.write_case(data, seqs)
    lengths = {s: frames for s in seqs}
    marker.write_text(json.dumps({"config": cfg, "lengths": lengths}))
    return lengths


def run_motskit(gt_dir, res_dir):
    from motskit.eval import evaluate, load_for_eval

    w0, c0 = time.perf_counter(), time.process_time()
    gt, res = load_for_eval(gt_dir, res_dir)
    w1, c1 = time.perf_counter(), time.process_time()
    rep = evaluate(gt, res, validate=False)  # read_txt has validated everything
    w2, c2 = time.perf_counter(), time.process_time()
    n = sum(len(d) for s in gt.values() for d in s.frames.values())
    m = sum(len(d) for s in res.values() for d in s.frames.values())
    return rep, dict(wall=w2 - w0, cpu=c2 - c0, read_wall=w1 - w0, eval_wall=w2 - w1, gt_masks=n, res_masks=m,
                     frames=sum(s.num_frames for s in gt.values()))


def run_trackeval(oracle, gt_dir, res_dir, lengths):
    w0, c0 = time.perf_counter(), time.process_time()
    te = oracle.run_trackeval(gt_dir, res_dir, lengths)
    return te, dict(wall=time.perf_counter() - w0, cpu=time.process_time() - c0)


def compare(oracle, rep, te) -> dict:
    n = bad = 0
    worst = 0.0
    for c in rep.classes:
        for key, ours in [("COMBINED_SEQ", rep.combined[c])] + [(s, rep.per_sequence[s][c]) for s in rep.per_sequence]:
            for name, v in oracle.flatten(te[key][c]).items():
                if name in ours:
                    n += 1
                    if ours[name] != v:
                        bad += 1
                        worst = max(worst, abs(float(ours[name]) - float(v)))
    return {"compared": n, "mismatches": bad, "max_abs_diff": worst}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="benchmarks/results", help="folder for eval_speed.json and the run record")
    ap.add_argument("--data", default=None, help="folder to generate the data in (reused if present)")
    ap.add_argument("--sequences", type=int, default=6)
    ap.add_argument("--frames", type=int, default=500)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeats", type=int, default=1)
    args = ap.parse_args(argv)
    oracle = _load(REPO / "tests" / "eval" / "trackeval_oracle.py", "trackeval_oracle")
    tmp = None
    if args.data is None:
        tmp = tempfile.TemporaryDirectory()
        data = Path(tmp.name)
    else:
        data = Path(args.data)
        data.mkdir(parents=True, exist_ok=True)
    lengths = generate(data, args.seed, args.sequences, args.frames)
    gt_dir, res_dir = data / "gt", data / "res"

    ms, ts = [], []
    for _ in range(args.repeats):
        rep, m = run_motskit(gt_dir, res_dir)
        ms.append(m)
        te, t = run_trackeval(oracle, gt_dir, res_dir, lengths)
        ts.append(t)
    agree = compare(oracle, rep, te)
    m_best = min(ms, key=lambda x: x["wall"])
    t_best = min(ts, key=lambda x: x["wall"])

    rows = [
        ("motskit (read+validate+evaluate)", m_best["wall"], m_best["cpu"]),
        ("  of which read + validate txt", m_best["read_wall"], None),
        ("  of which evaluate", m_best["eval_wall"], None),
        ("TrackEval 1.3.0 (file-based)", t_best["wall"], t_best["cpu"]),
    ]
    print(f"\n{m_best['frames']} frames, {m_best['gt_masks']} GT masks ({m_best['gt_masks'] / m_best['frames']:.1f}/frame), "
          f"{m_best['res_masks']} result masks, 1242x375, {len(lengths)} sequences; "
          f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")
    print(f"{'':34s} {'wall s':>8s} {'cpu s':>8s}")
    for name, w, c in rows:
        print(f"{name:34s} {w:8.2f} {'' if c is None else f'{c:8.2f}'}")
    print(f"speed-up (wall): {t_best['wall'] / m_best['wall']:.2f}x")
    print(f"agreement: {agree['compared']} numbers compared, {agree['mismatches']} mismatches "
          f"(max abs diff {agree['max_abs_diff']:.3g})")
    print(f"car: sMOTSA {100 * rep.combined['car']['sMOTSA']:.2f} HOTA {100 * rep.combined['car']['HOTA']:.2f}; "
          f"pedestrian: sMOTSA {100 * rep.combined['pedestrian']['sMOTSA']:.2f} "
          f"HOTA {100 * rep.combined['pedestrian']['HOTA']:.2f}")

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    doc = {"motskit": ms, "trackeval": ts, "agreement": agree, "sequences": lengths,
           "load_average": os.getloadavg(), "cpus": os.cpu_count(),
           "metrics": {"combined": rep.combined, "mean": rep.mean}}
    tmpf = out / "eval_speed.json.tmp"
    tmpf.write_text(json.dumps(doc, indent=2))
    os.replace(tmpf, out / "eval_speed.json")
    sys.path.insert(0, str(REPO / "src"))
    from motskit.runinfo import write_run_record

    write_run_record(out, config=vars(args), seed=args.seed, name="eval_speed.run.json")
    if tmp is not None:
        tmp.cleanup()
    print(f"eval seconds: motskit {m_best['wall']:.2f} trackeval {t_best['wall']:.2f}")
    return 0 if agree["mismatches"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
