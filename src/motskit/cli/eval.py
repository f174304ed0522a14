"""`motskit eval`: KITTI MOTS metrics (TrackEval-equal) of a results folder against GT."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from motskit.fileio import atomic_write_text
from motskit.runinfo import versions, write_run_record


def register(sub) -> None:
    p = sub.add_parser("eval", help="evaluate KITTI MOTS results (sMOTSA, MOTSA, HOTA, IDF1, ...)",
                       description="KITTI MOTS metrics of a results folder against ground truth, equal to "
                                   "TrackEval's: sMOTSA, MOTSA, MOTSP, HOTA (DetA, AssA, LocA), IDF1, counts. "
                                   "The mean row is the class average (ratios averaged, counts summed).")
    p.add_argument("--gt", required=True, help="folder of GT <seq>.txt, or a KITTI MOTS root holding instances_txt/")
    p.add_argument("--results", required=True, help="folder of result <seq>.txt (one per GT sequence)")
    p.add_argument("--seqmap", default=None, help="seqmap file (`seq empty first last`): sequences and lengths")
    p.add_argument("--classes", nargs="+", default=["car", "pedestrian"], help="classes to evaluate")
    p.add_argument("--json", default=None, metavar="FILE",
                   help="write all metrics (per class, mean, per sequence) to this file (checked before evaluating)")
    p.add_argument("--per-sequence", action="store_true", help="also print one table per sequence")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=run)


def run(args) -> int:
    from motskit.eval import evaluate, load_for_eval

    from motskit.app.checks import check_output_file

    if args.json:
        check_output_file(args.json, "--json")
    t0 = time.perf_counter()
    progress = sys.stderr.isatty() and not args.quiet
    gt, res = load_for_eval(args.gt, args.results, seqmap=args.seqmap, progress=progress)
    report = evaluate(gt, res, classes=tuple(args.classes), validate=False, progress=progress)
    secs = time.perf_counter() - t0
    n_frames = sum(s.num_frames for s in gt.values())
    print(f"KITTI MOTS evaluation: {len(gt)} sequence(s), {n_frames} frames ({secs:.2f} s); ratios in %")
    print(report.format_table())
    empty = [c for c in report.classes if report.combined[c]["TP"] + report.combined[c]["FN"] == 0]
    if empty and len(report.classes) > 1:
        print(f"* the mean row averages in {', '.join(empty)}, which {'has' if len(empty) == 1 else 'have'} "
              f"no ground truth in these sequences; --classes "
              f"{' '.join(c for c in report.classes if c not in empty) or '...'} leaves "
              f"{'it' if len(empty) == 1 else 'them'} out")
    if args.per_sequence:
        for seq in sorted(report.per_sequence):
            print(f"\nsequence {seq}")
            for c in report.classes:
                v = report.per_sequence[seq][c]
                print(f"  {c}: sMOTSA {100 * v['sMOTSA']:.2f} MOTSA {100 * v['MOTSA']:.2f} "
                      f"HOTA {100 * v['HOTA']:.2f} IDF1 {100 * v['IDF1']:.2f} IDS {v['IDS']}")
    if args.json:
        out = Path(args.json)
        out.parent.mkdir(parents=True, exist_ok=True)
        doc = report.to_json()
        doc["run"] = {"gt": str(args.gt), "results": str(args.results), "seqmap": args.seqmap,
                      "classes": list(args.classes), "seconds": secs, "versions": versions()}
        atomic_write_text(out, json.dumps(doc, indent=2))
        write_run_record(out.parent, config=doc["run"], name=f"{out.stem}.run.json")
        print(f"wrote {out}")
    return 0
