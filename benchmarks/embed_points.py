"""Points per object vs ID switches vs milliseconds, to choose the CPU default point count;
and the ID switches of geometry-only tracking with the same tracker.

    .venv/bin/python benchmarks/embed_points.py --data SYNTH_TEST_ROOT --embedder CKPT
        [--tracker default] [--points 32,64,128,256,512,1000] [--json benchmarks/results/embed_points.json]

For each foreground count n (environment n/2): track the GT masks (ids stripped) of every
sequence of --data with the tracker and the embedder at n points, evaluate (IDS, AssA), and
time the embedding (point clouds + network) per frame of those sequences and for a 30-object
1242x375 frame, for the checkpoint's network and for the spec's full-width network
(untrained; time only). The CPU default is the smallest n whose IDS is within 15% (or 2
switches) of the best n (10% picked 1000+500 for 31 vs 35 IDS at 11x the time). Run with nice; the CPU is shared, so times are medians.
Also printed: the embedding distance scale (same-id / other-id distance quantiles between
consecutive frames, as stored in checkpoints by training) to check tracker thresholds against.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))

from pointcloud import scene  # noqa: E402

from motskit import config as cfgmod  # noqa: E402
from motskit.data import masks as mk  # noqa: E402
from motskit.data.containers import Detections  # noqa: E402
from motskit.data.kitti_mots import KittiMOTSLayout  # noqa: E402
from motskit.models.pointtrack.config import EmbedderConfig, PointCloudConfig  # noqa: E402
from motskit.models.pointtrack.embedder import Embedder, build_model, load_embedder  # noqa: E402
from motskit.app.validation import track_and_evaluate  # noqa: E402


def time_embed(emb: Embedder, img, dets, repeats=5) -> float:
    emb.embed(img, dets)
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        emb.embed(img, dets)
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts)) * 1e3


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", required=True)
    ap.add_argument("--embedder", required=True)
    ap.add_argument("--tracker", default="default")
    ap.add_argument("--points", default="32,64,128,256,512,1000")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--json", default="benchmarks/results/embed_points.json")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    layout = KittiMOTSLayout(args.data)
    seqs = layout.sequences()
    base = load_embedder(args.embedder, "cpu", points=None)
    counts = [int(x) for x in args.points.split(",")]
    geo = track_and_evaluate(layout, seqs, None, args.tracker)

    img, masks, classes = scene(30)
    d30 = Detections.from_bitmaps(masks, classes)
    d30.rles = mk.encode(masks)
    full_cfg = EmbedderConfig(mode=base.cfg.mode)
    full_model = build_model(full_cfg)
    # a typical frame of the data for the per-frame time
    gt0 = layout.load_gt(seqs[0])
    t_mid = sorted(gt0.frames)[len(gt0.frames) // 2]
    fimg, fdet = layout.read_image(seqs[0], t_mid), gt0.frames[t_mid]

    rows = []
    for n in counts:
        pts = cfgmod.from_dict(PointCloudConfig, {**cfgmod.to_dict(base.cfg.points), "n_fg": n, "n_env": max(1, n // 2)})
        emb = Embedder(base.model, base.cfg, "cpu", pts)
        res = track_and_evaluate(layout, seqs, emb, args.tracker)
        full = Embedder(full_model, full_cfg, "cpu", pts)
        rows.append({"n_fg": n, "n_env": pts.n_env, "IDS": res["IDS"], "AssA": res["AssA"],
                     "car_IDS": res["car"]["IDS"], "ped_IDS": res["pedestrian"]["IDS"], "distances": res["distances"],
                     "ms_frame": time_embed(emb, fimg, fdet), "ms_30": time_embed(emb, img, d30),
                     "ms_30_full_net": time_embed(full, img, d30, repeats=2 if n >= 512 else 3)})
        print(rows[-1], flush=True)
    best = min(r["IDS"] for r in rows)
    ok = [r for r in rows if r["IDS"] <= max(best * 1.15, best + 2)]
    choice = min(ok, key=lambda r: r["n_fg"])
    print(f"\n{len(seqs)} sequences of {args.data}, tracker '{args.tracker}', embedder {args.embedder} "
          f"(trained at {base.cfg.points.n_fg}+{base.cfg.points.n_env}); frame {seqs[0]}/{t_mid}: {len(fdet)} objects")
    hdr = f"{'points fg+env':>14s} {'IDS':>5s} {'car':>5s} {'ped':>5s} {'AssA':>6s} {'ms/frame':>9s} {'ms 30 obj':>10s} {'ms 30 obj full net':>19s}"
    print(hdr)
    print(f"{'geometry only':>14s} {geo['IDS']:5d} {geo['car']['IDS']:5d} {geo['pedestrian']['IDS']:5d} {geo['AssA']:6.3f}")
    for r in rows:
        print(f"{str(r['n_fg']) + '+' + str(r['n_env']):>14s} {r['IDS']:5d} {r['car_IDS']:5d} {r['ped_IDS']:5d} "
              f"{r['AssA']:6.3f} {r['ms_frame']:9.1f} {r['ms_30']:10.1f} {r['ms_30_full_net']:19.1f}")
    print(f"CPU default: {choice['n_fg']}+{choice['n_env']} (smallest count within 15% of the best IDS {best})")
    d = choice["distances"]
    print(f"embedding distance scale at {choice['n_fg']}+{choice['n_env']} (GT ids, consecutive frames, "
          f"quantiles {d['quantiles']}): same id {d['same_id']['q']} ({d['same_id']['pairs']} pairs), "
          f"other id of the class {d['other_id']['q']} ({d['other_id']['pairs']} pairs)")
    out = {"data": args.data, "embedder": args.embedder, "tracker": args.tracker, "geometry": geo, "rows": rows,
           "choice": [choice["n_fg"], choice["n_env"]]}
    p = Path(args.json)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
