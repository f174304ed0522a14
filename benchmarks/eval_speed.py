"""Evaluation speed: motskit's in-memory KITTI MOTS metrics vs TrackEval 1.3.0, same files.

Generates (or reuses with --data) 3,000 frames x ~20 masks at 1242x375: 6 sequences of 500
frames of moving, mutually occluding ellipses with ignore regions (GT), and a perturbed
tracker output (jittered masks, misses, id switches, class swaps, FPs, some inside ignore
regions). Times, in one process, motskit (reading and validating the txt files + evaluate)
and TrackEval (its file-based KittiMOTS evaluation with HOTA, CLEAR, Identity), checks that
every number agrees, prints a table, writes JSON and a run record.

    python benchmarks/eval_speed.py [--out DIR] [--data DIR] [--repeats N]

Correctness is checked first (untimed); then motskit and TrackEval run in interleaved rounds
(benchmarks/_harness.py: the order alternates, wall and process CPU time of each, minimum and
median), and motskit's two parts (read + validate, evaluate) are timed separately. Writes
benchmarks/results/eval_speed.json (run record + rows). The last line reads
`eval seconds (min wall): motskit <s> trackeval <s>`.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import sys
import tempfile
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

    gt, res = load_for_eval(gt_dir, res_dir)
    rep = evaluate(gt, res, validate=False)  # read_txt has validated everything
    return rep, gt, res


def run_trackeval(oracle, gt_dir, res_dir, lengths):
    return oracle.run_trackeval(gt_dir, res_dir, lengths)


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
    ap.add_argument("--out", default=None, help="folder for eval_speed.json (default benchmarks/results)")
    ap.add_argument("--data", default=None, help="folder to generate the data in (reused if present)")
    ap.add_argument("--sequences", type=int, default=6)
    ap.add_argument("--frames", type=int, default=500)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeats", type=int, default=5, help="interleaved rounds (motskit, TrackEval)")
    ap.add_argument("--warmup", type=int, default=0, help="untimed rounds first (the file cache is warm anyway "
                    "after generating or a first check run)")
    args = ap.parse_args(argv)
    import _harness as H

    run = H.record(args, seed=args.seed)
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

    # correctness first (untimed; also warms the file cache for both)
    rep, gt, res = run_motskit(gt_dir, res_dir)
    te = run_trackeval(oracle, gt_dir, res_dir, lengths)
    agree = compare(oracle, rep, te)
    n_gt = sum(len(d) for s in gt.values() for d in s.frames.values())
    n_res = sum(len(d) for s in res.values() for d in s.frames.values())
    frames = sum(s.num_frames for s in gt.values())
    del gt, res, te

    # the split of motskit's time: read + validate the txt files, then evaluate
    from motskit.eval import evaluate, load_for_eval

    loaded = {}
    parts = H.interleaved({
        "read + validate": lambda: loaded.update(zip(("gt", "res"), load_for_eval(gt_dir, res_dir))),
        "evaluate": lambda: evaluate(loaded["gt"], loaded["res"], validate=False) if loaded else None,
    }, repeats=max(1, args.repeats // 2), warmup=1, rotate=False)
    loaded.clear()
    t = H.interleaved({"motskit": lambda: run_motskit(gt_dir, res_dir),
                       "TrackEval": lambda: run_trackeval(oracle, gt_dir, res_dir, lengths)},
                      repeats=args.repeats, warmup=args.warmup)
    sm, sp = t.summary("s"), parts.summary("s")
    rows = []
    for name, label in (("motskit", "motskit 0.1.0 (read + validate + evaluate)"), ("TrackEval", "TrackEval 1.3.0 (file-based)")):
        rows.append({"name": name, "label": label, "wall_s": sm[name]["wall_s"], "cpu_s": sm[name]["cpu_s"]})
    for name in ("read + validate", "evaluate"):
        rows.append({"name": f"motskit: {name}", "label": f"  of which {name}", "wall_s": sp[name]["wall_s"],
                     "cpu_s": sp[name]["cpu_s"]})
    ratios = {f"{kind}_{stat}": t.ratio("TrackEval", "motskit", stat, kind)
              for kind in ("wall", "cpu") for stat in ("min", "median")}

    print(f"\n{frames} frames, {n_gt} GT masks ({n_gt / frames:.1f}/frame), {n_res} result masks, 1242x375, "
          f"{len(lengths)} sequences; {args.repeats} interleaved rounds; load {t.load_before} -> {t.load_after} "
          f"on {run['machine']['cpus']} CPUs ({run['machine']['cpu_model']})")
    print(H.table(["", "wall s min", "wall s median", "CPU s min", "CPU s median"],
                  [[r["label"], r["wall_s"]["min"], r["wall_s"]["median"], r["cpu_s"]["min"], r["cpu_s"]["median"]]
                   for r in rows]))
    print("TrackEval / motskit: " + ", ".join(f"{k} {v:.2f}x" for k, v in ratios.items()))
    print(f"agreement: {agree['compared']} numbers compared, {agree['mismatches']} mismatches "
          f"(max abs diff {agree['max_abs_diff']:.3g})")
    print(f"car: sMOTSA {100 * rep.combined['car']['sMOTSA']:.2f} HOTA {100 * rep.combined['car']['HOTA']:.2f}; "
          f"pedestrian: sMOTSA {100 * rep.combined['pedestrian']['sMOTSA']:.2f} "
          f"HOTA {100 * rep.combined['pedestrian']['HOTA']:.2f}")
    extra = {"data": {"frames": frames, "gt_masks": n_gt, "res_masks": n_res, "sequences": lengths,
                      "size": [375, 1242]},
             "speedup": ratios, "agreement": agree, "load": {"timed": [t.load_before, t.load_after]},
             "raw_s": {"wall": t.wall, "cpu": t.cpu},
             "metrics": {"combined": rep.combined, "mean": rep.mean}}
    p = H.write_result("eval_speed", rows, run, extra, out_dir=args.out)
    if tmp is not None:
        tmp.cleanup()
    print(f"wrote {p}")
    print(f"eval seconds (min wall): motskit {sm['motskit']['wall_s']['min']:.2f} "
          f"trackeval {sm['TrackEval']['wall_s']['min']:.2f}")
    return 0 if agree["mismatches"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
