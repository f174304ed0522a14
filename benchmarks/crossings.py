"""Identity switches on synthetic look-alike crossings: what the bundled embedder adds to
each tracker preset, on ground-truth masks (ids stripped), so only association is measured.

    python benchmarks/crossings.py [--seed 303] [--sequences 4] [--frames 80]

The crossing scenario of `motskit synth` makes pairs of look-alike objects pass or swap
places: geometry alone cannot tell them apart there, appearance can. The generator seed is
one no bundled model was trained, tuned or chosen on (seg_ap.py lists the used ones), and
this script refuses those. Writes benchmarks/results/crossings.json.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _harness as H  # noqa: E402
from seg_ap import USED_SEEDS  # noqa: E402

from motskit.app.validation import track_and_evaluate  # noqa: E402
from motskit.data.kitti_mots import KittiMOTSLayout  # noqa: E402
from motskit.models.pointtrack.embedder import load_embedder  # noqa: E402

USED = {**USED_SEEDS, 202: "tracker rules with the embedder (earlier default preset)"}
BUNDLED = "src/motskit/weights/pointtrack_synth_cpu.pt"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seed", type=int, default=303)
    ap.add_argument("--sequences", type=int, default=4)
    ap.add_argument("--frames", type=int, default=80)
    ap.add_argument("--embedder", default=BUNDLED)
    ap.add_argument("--trackers", nargs="+", default=["default", "paper", "pointtrack"])
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", default="crossings")
    args = ap.parse_args(argv)
    if args.seed in USED:
        ap.error(f"seed {args.seed} was used for {USED[args.seed]}")
    torch.set_num_threads(args.threads)
    run = H.record(args, seed=args.seed)
    motskit = str(Path(sys.executable).with_name("motskit"))
    emb = load_embedder(args.embedder, "cpu")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "crossing"
        subprocess.run([motskit, "synth", "--out", str(data), "--sequences", str(args.sequences), "--frames",
                        str(args.frames), "--scenario", "crossing", "--seed", str(args.seed), "--quiet"], check=True)
        layout = KittiMOTSLayout(data)
        seqs = layout.sequences()
        cache: dict = {}
        for tracker in args.trackers:
            for name, e in (("geometry only", None), ("embedder", emb)):
                res = track_and_evaluate(layout, seqs, e, tracker, cache=cache)
                rows.append({"key": f"{tracker}/{name}", "tracker": tracker, "input": name, "IDS": res["IDS"], "AssA": 100 * res["AssA"],
                             "car_IDS": res["car"]["IDS"], "pedestrian_IDS": res["pedestrian"]["IDS"]})
                print(rows[-1], flush=True)
    print(H.table(["tracker", "input", "IDS", "car", "pedestrian", "AssA"],
                  [[r["tracker"], r["input"], r["IDS"], r["car_IDS"], r["pedestrian_IDS"], r["AssA"]] for r in rows]))
    p = H.write_result(args.out, rows, run, extra={
        "data": f"motskit synth --sequences {args.sequences} --frames {args.frames} --scenario crossing "
                f"--seed {args.seed}", "embedder": args.embedder, "seeds_not_used": USED})
    print(f"wrote {p}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
