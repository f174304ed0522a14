"""Peak resident memory of `motskit associate` and `motskit track` against input length.

Each command runs in its own child process; its peak RSS is the kernel's ru_maxrss of that
child (os.wait4), so nothing of this script is counted.

1. associate: `motskit associate --detections DIR --out OUT` on the real PointTrack car
   tracks of the KITTI MOTS test split (17 sequences, ~37,000 masks, default preset with
   offline stitching). Target: < 1.5 GB (the in-memory version was killed at 17 GB).
2. track: the tracking loop of `motskit track` (motskit.app.track.track_one: tracker,
   KITTI MOTS txt, trajectories JSONL, box CSV and overlay video, all streamed) on the first
   SHORT and LONG frames of a LONG-frame folder of 1242x375 images, with a replay segmenter that gives
   each frame the real masks of PointTrack's car sequence 0014 (850 frames, ~8.5 masks per
   frame, cycled), so 2,000 frames take minutes on a CPU instead of hours of SOLOv2. Target:
   LONG within 20% of SHORT. `--impl old --src DIR` runs the same loop of an older checkout
   (motskit.pipeline.track_one, which kept every frame until the end).

    python benchmarks/memory.py [--data ../shared/data/real] [--short 200] [--long 2000]
        [--src PATH --impl old]   # the track loop of another checkout (e.g. `git archive` of an older commit)

Writes benchmarks/results/memory.json (rows: case, frames, peak_rss_mb, seconds, rc).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import _harness as H

REPO = H.REPO


def run_child(cmd: list[str], env: dict, log: Path) -> dict:
    t0 = time.perf_counter()
    with open(log, "w") as f:
        p = subprocess.Popen(cmd, stdout=f, stderr=subprocess.STDOUT, env=env)
        _, status, ru = os.wait4(p.pid, 0)
    p.returncode = os.waitstatus_to_exitcode(status)
    return {"peak_rss_mb": round(ru.ru_maxrss / 1024.0, 1), "seconds": round(time.perf_counter() - t0, 1),
            "rc": p.returncode, "log_tail": log.read_text()[-400:]}


def blank_frames(out: Path, frames: int, size=(375, 1242)) -> Path:
    """An image folder of `frames` grey frames (hard links of one PNG)."""
    import cv2
    import numpy as np

    out.mkdir()
    first = out / "000000.png"
    cv2.imwrite(str(first), np.full((*size, 3), 90, np.uint8))
    for t in range(1, frames):
        os.link(first, out / f"{t:06d}.png")
    return out


def child_track(args) -> int:
    """Run in a fresh process: the track loop over args.frames frames (see the docstring)."""
    import numpy as np

    from motskit.data import kitti_mots as km
    from motskit.pipeline import MOTSPipeline
    from motskit.tracking import Tracker, load_tracker_config

    seq = km.read_txt(Path(args.data) / "pointtrack_kitti_mots_test" / "car" / "0014.txt", ignore_ids=True)

    class Replay:
        """Each frame t gets the RLE masks of frame t mod 850 (ids stripped, score 0.9)."""

        def __init__(self):
            self.t = 0

        def predict(self, images, min_score=0.0):
            d = seq.frame(self.t % seq.num_frames)
            self.t += 1
            from motskit.data.containers import Detections

            return [Detections(d.height, d.width, d.classes, np.full(len(d), 0.9), np.full(len(d), -1),
                               rles=list(d.get_rles()))]

    pipe = MOTSPipeline(Replay(), Tracker(load_tracker_config("default")))
    out = Path(args.out)
    if args.impl == "new":
        from motskit.app.track import track_one

        n = track_one(pipe, args.video, out / "seq.txt", out / "seq_overlay.mp4", max_frames=args.frames,
                      progress=False, trajectories=out / "seq_trajectories.jsonl", boxes=out / "seq_boxes.csv")
    else:
        from motskit.pipeline import track_one

        n = track_one(pipe, Path(args.video), out / "seq.txt", out / "seq_overlay.mp4", max_frames=args.frames,
                      progress=False)
    print(f"tracked {n} frames")
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", default=str(REPO.parent / "shared" / "data" / "real"))
    ap.add_argument("--short", type=int, default=200)
    ap.add_argument("--long", type=int, default=2000)
    ap.add_argument("--src", default=None, help="PYTHONPATH for the motskit to measure (default: this checkout)")
    ap.add_argument("--skip-associate", action="store_true")
    ap.add_argument("--skip-track", action="store_true")
    ap.add_argument("--impl", choices=("new", "old"), default="new",
                    help="track loop: motskit.app.track.track_one (new) or motskit.pipeline.track_one (old)")
    ap.add_argument("--child-track", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--frames", type=int, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--video", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--out", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--json", default=None, help="result file (default benchmarks/results/memory.json)")
    args = ap.parse_args()
    if args.child_track:
        return child_track(args)
    run = H.record(args)
    data = Path(args.data)
    env = dict(os.environ)
    src = Path(args.src) if args.src else REPO / "src"
    env["PYTHONPATH"] = str(src)
    motskit = [sys.executable, "-m", "motskit.cli.main"]
    rows = []
    with tempfile.TemporaryDirectory(prefix="motskit-mem-") as tmp:
        tmp = Path(tmp)
        if not args.skip_associate:
            dets = data / "pointtrack_kitti_mots_test" / "car"
            r = run_child([*motskit, "associate", "--detections", str(dets), "--out", str(tmp / "assoc"), "--quiet"],
                          env, tmp / "assoc.log")
            n_masks = sum(1 for f in sorted((tmp / "assoc").glob("*.txt")) for _ in open(f)) if r["rc"] == 0 else None
            rows.append({"case": "associate real car (17 seqs)", "frames": None, "masks_out": n_masks, **r})
            print(rows[-1])
        if not args.skip_track:
            video = blank_frames(tmp / "frames", args.long)
            for n in (args.short, args.long):
                (tmp / f"track{n}").mkdir()
                r = run_child([sys.executable, __file__, "--child-track", "--impl", args.impl, "--frames", str(n),
                               "--video", str(video), "--out", str(tmp / f"track{n}"), "--data", str(data)],
                              env, tmp / f"track{n}.log")
                lines = sum(1 for _ in open(tmp / f"track{n}" / "seq.txt")) if r["rc"] == 0 else None
                rows.append({"case": f"track loop ({args.impl}), replayed real masks", "frames": n,
                             "masks_out": lines, **r})
                print(rows[-1])
    short = next((r for r in rows if r.get("frames") == args.short), None)
    long_ = next((r for r in rows if r.get("frames") == args.long), None)
    extra = {"src": str(src), "impl": args.impl}
    if short and long_:
        extra["track_long_over_short"] = round(long_["peak_rss_mb"] / short["peak_rss_mb"], 3)
    assoc = next((r for r in rows if r["case"].startswith("associate")), None)
    if assoc:
        extra["associate_peak_rss_mb"] = assoc["peak_rss_mb"]
    print(H.table(["case", "frames", "peak RSS MB", "s", "rc"],
                  [[r["case"], r.get("frames") or "-", r["peak_rss_mb"], r["seconds"], r["rc"]] for r in rows]))
    for k, v in extra.items():
        print(f"{k}: {v}")
    out = Path(args.json) if args.json else None
    name = out.stem if out else "memory"
    path = H.write_result(name, rows, run, extra=extra, out_dir=out.parent if out else None)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
