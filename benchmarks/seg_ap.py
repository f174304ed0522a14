"""Mask AP of the bundled SOLOv2 checkpoint on a synthetic split no choice was ever made on.

    .venv/bin/python benchmarks/seg_ap.py [--seed 1617] [--sequences 8] [--frames 30]
        [--weights src/motskit/weights/solov2_tiny_synth.pt] [--work DIR] [--json benchmarks/results/seg_ap.json]

The recipe (configs/train_seg_synth.yaml) trained on generator seed 0 and chose the recipe,
the checkpoint and the inference settings on seed 0's held-out sequences and on seeds 1 and 2;
the tracker's pipeline benchmark uses seeds 5-7 and the crossing tests 101. This script
generates the same kind of split (`motskit synth`, 960x288, the recipe's sizes) with a seed
none of those used (default 1617), evaluates the checkpoint on all its frames with
`motskit eval-seg`, and stores the numbers with the run record. Nothing is chosen on this
split: it is for reporting only.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import _harness as H

USED_SEEDS = {0: "training + validation (recipe, checkpoint)", 1: "second seed (recipe, checkpoint)",
              2: "inference settings", 5: "pipeline tracking (choosing emb_close)",
              6: "pipeline tracking (choosing emb_close)", 7: "pipeline tracking (reported)", 101: "crossing tests"}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seed", type=int, default=1617)
    ap.add_argument("--sequences", type=int, default=8)
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--size", default="960x288")
    ap.add_argument("--weights", default="src/motskit/weights/solov2_tiny_synth.pt")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--work", default=None, help="folder for the generated split (default: a temporary one)")
    ap.add_argument("--json", default="benchmarks/results/seg_ap.json")
    args = ap.parse_args(argv)
    if args.seed in USED_SEEDS:
        ap.error(f"seed {args.seed} was used for {USED_SEEDS[args.seed]}")
    run = H.record(args, seed=args.seed)
    motskit = str(Path(sys.executable).with_name("motskit"))
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(args.work or tmp)
        data = work / f"synth_seed{args.seed}"
        if not (data / "instances_txt").is_dir():
            subprocess.run([motskit, "synth", "--out", str(data), "--sequences", str(args.sequences), "--frames",
                            str(args.frames), "--size", args.size, "--seed", str(args.seed), "--quiet"], check=True)
        out = work / "eval_seg.json"
        t = H.measure(lambda: subprocess.run([motskit, "eval-seg", "--weights", args.weights, "--data", str(data),
                                              "--split", "all", "--threads", str(args.threads), "--json", str(out)],
                                             check=True), repeats=1, warmup=0)
        res = json.loads(out.read_text())
    row = {"weights": args.weights, "data": f"motskit synth --sequences {args.sequences} --frames {args.frames} "
                                            f"--size {args.size} --seed {args.seed}", "split": "all",
           "seed": args.seed, "result": res, "eval_wall_s": t.stat("run", "min", unit="s")}
    p = H.write_result(Path(args.json).stem, [row], run, out_dir=Path(args.json).parent,
                       extra={"seeds_used_for_choosing_or_other_reports": USED_SEEDS})
    print(json.dumps(res, indent=2)[:2000])
    print(f"wrote {p}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
