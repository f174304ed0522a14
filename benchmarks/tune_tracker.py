"""Tune the `default` tracker preset as data: every trial is written down, choices use TUNE data only.

Coordinate descent from the current `default` preset over a fixed list of candidate values
(`GRID`), one key at a time, in order: a value is kept when it raises the objective (mean HOTA
over both classes x the TUNE_PROFILES of benchmarks/association.py x seeds, on the TUNE
sequences only) by more than `--min-gain` points. The REPORT sequences are never loaded.

Every trial's rows go to benchmarks/results/tuning/trials.jsonl, one JSON object per
(trial, class, profile, seed): the trial's config diff from the starting preset, split, profile,
seed, HOTA / AssA / IDS; benchmarks/results/tuning/summary.json has the objective of each
trial and the chosen diff. Copy the chosen values into motskit.tracking.config._DEFAULT by
hand (the preset stays readable code) and rerun benchmarks/association.py for the report.
The committed trials.jsonl is the run that chose today's default (against the 3-size pseudo-GT
of benchmarks/association.py); its diffs are relative to the preset it started from, whose
values are the `default` preset at the commit named in summary.json's run record.

    python benchmarks/tune_tracker.py [--max-frames 100] [--seeds 0 1 2]

With `--trials FILE.json` (a list of {"note": ..., "diff": {dotted key: value}}) it evaluates
those named variants of the `default` preset instead of the grid (an ablation or a proposed
rule), on the same TUNE data, and writes tuning/<--name>.jsonl and tuning/<--name>.json with
the objective per class and per profile of each.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))
import _harness as H  # noqa: E402
import association as B  # noqa: E402

from motskit import config as cfgmod  # noqa: E402
from motskit.tracking.config import PRESETS, TrackerConfig, diff, load_tracker_config  # noqa: E402

GRID = [  # (dotted key, values tried besides the current one)
    ("gate.centre", [0.8, 1.25]),
    ("gate.new", [1.5, 3.0]),
    ("gate.area_ratio", [0.0, 2.0, 4.0]),
    ("car.recovery", [0.5, 1.0, 1.5]),
    ("pedestrian.recovery", [0.0, 0.5, 1.5]),
    ("lifecycle.keep_alive", [8, 15]),
    ("lifecycle.birth_score", [0.3, 0.5]),
    ("motion.momentum", [0.3, 0.7]),
    ("motion.cmc_min_tracks", [0, 5]),
    ("lifecycle.min_hits", [2]),
    ("lifecycle.lost_per_hit", [2.0, 3.0, 4.0]),
]


def with_value(data: dict, key: str, value) -> dict:
    sec, name = key.split(".")
    return cfgmod._deep_update(data, {sec: {name: value}})


def evaluate(cfg: TrackerConfig, data: dict) -> list[dict]:
    """Rows (class, profile, seed, metrics) of cfg on the cached TUNE detections."""
    rows = []
    for (cls_name, prof, seed), (gt, dets) in data.items():
        res = {s: B.run_motskit(cfg, dets[s])[0] for s in gt}
        r = B.score(gt, res, cls_name)
        rows.append({"class": cls_name, "profile": prof, "seed": seed, "split": "tune",
                     "HOTA": r["HOTA"], "AssA": r["AssA"], "IDS": r["IDS"]})
    return rows


def objective(rows: list[dict]) -> float:
    """Mean HOTA (points) of the class means: each class counts alike."""
    by = {}
    for r in rows:
        by.setdefault(r["class"], []).append(r["HOTA"])
    return 100 * float(np.mean([np.mean(v) for v in by.values()]))


def breakdown(rows: list[dict]) -> dict:
    """{class: {profile: mean HOTA points}} of one trial's rows."""
    out: dict = {}
    for r in rows:
        out.setdefault(r["class"], {}).setdefault(r["profile"], []).append(100 * r["HOTA"])
    return {c: {p: float(np.mean(v)) for p, v in ps.items()} for c, ps in out.items()}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--root", default=str(B.DEFAULT_ROOT))
    ap.add_argument("--max-frames", type=int, default=100)
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    ap.add_argument("--min-gain", type=float, default=0.05, help="HOTA points a change must add")
    ap.add_argument("--out", default=str(H.RESULTS / "tuning"))
    ap.add_argument("--trials", default=None, help="JSON list of {note, diff}: evaluate these variants, not the grid")
    ap.add_argument("--name", default="trials", help="file stem under --out for this run's trials")
    ap.add_argument("--classes", nargs="+", default=list(B.CLASSES), choices=list(B.CLASSES))
    a = ap.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    record = H.record(a, seed=a.seeds[0])
    root = Path(a.root)
    data = {}
    for cls_name in a.classes:
        names = B.split_names(root, cls_name, "tune")
        assert set(names) == set(B.TUNE[cls_name]), "tuning reads the TUNE sequences only"
        gt = B.load_class(root, cls_name, names, a.max_frames)
        for prof in B.TUNE_PROFILES:
            for seed in a.seeds:
                data[(cls_name, prof, seed)] = (gt, B.make_dets(gt, cls_name, prof, seed))
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    trials_path = out / f"{a.name}.jsonl"
    start = cfgmod._deep_update({}, PRESETS["default"])
    base_cfg = load_tracker_config("default")
    current, history = start, []

    def trial(data_dict, note):
        cfg = cfgmod.from_dict(TrackerConfig, data_dict)
        t0 = time.perf_counter()
        rows = evaluate(cfg, data)
        obj = objective(rows)
        d = diff(cfg, base_cfg)
        k = len(history)
        with open(trials_path, "a") as f:
            for r in rows:
                f.write(json.dumps(dict(r, trial=k, diff=d, note=note), default=float) + "\n")
        per = breakdown(rows)
        history.append({"trial": k, "note": note, "diff": d, "objective": obj, "by_class_profile": per,
                        "seconds": round(time.perf_counter() - t0, 1)})
        print(f"trial {k:3d} {note:<36} objective {obj:.3f}  " + "  ".join(
            f"{c} " + "/".join(f"{v:.2f}" for v in ps.values()) for c, ps in per.items()) + f"  diff {d}", flush=True)
        return obj

    trials_path.write_text("")
    if a.trials:
        spec = json.loads(Path(a.trials).read_text())
        trial(current, "start: default preset")
        for t in spec:
            cand = current
            for key, v in t["diff"].items():
                cand = with_value(cand, key, v)
            trial(cand, t["note"])
        H.write_result(a.name, history, record, out_dir=out, extra={
            "trials_file": spec, "tune_sequences": B.TUNE, "tune_profiles": B.TUNE_PROFILES,
            "classes": a.classes, "seeds": a.seeds, "max_frames": a.max_frames})
        return 0
    best = trial(current, "start: default preset")
    for key, values in GRID:
        for v in values:
            cand = with_value(current, key, v)
            obj = trial(cand, f"{key}={v}")
            if obj > best + a.min_gain:
                best, current = obj, cand
                print(f"    kept {key}={v}", flush=True)
    chosen = diff(cfgmod.from_dict(TrackerConfig, current), base_cfg)
    H.write_result("summary", history, record, out_dir=out, extra={
        "chosen_diff": chosen, "objective": best, "grid": GRID, "tune_sequences": B.TUNE,
        "tune_profiles": B.TUNE_PROFILES, "seeds": a.seeds, "max_frames": a.max_frames})
    print(f"chosen diff from the default preset: {chosen} (objective {best:.3f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
