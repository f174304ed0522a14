"""Spatial Embeddings clustering: motskit's `cluster` (on the CPU its greedy walk with
box-pruned proposal tests, on a GPU its batched rounds) against the straightforward
per-candidate loop (`cluster_ref.cluster_reference`, one host sync per candidate seed, as
the reference implementation loops), interleaved on the same raw maps.

Maps: synthetic raw SE maps at KITTI size (375 x 1242; motskit.models.spatial_embeddings.
synthetic), not a trained network's output: objects whose embeddings point at their centre
with a scatter, seed maps peaking inside objects (sigmoid >= 0.94 over about half of each
object's pixels: thousands of candidate seeds per object, as a trained seed map, which
regresses the instance's Gaussian score, is near 1 wherever the embedding lands near the
centre), noisy logits. The first six maps go from clean (4 objects, embeddings tight: 4 seeds
visited, one per object) to scattered (more candidates fall outside their object's proposal
and are visited and rejected). The last two add confident false-positive speckles (3-9 px,
below min_pixel), which a real network's seed map has and which cost the per-candidate loop
one full iteration each. The seed paper's 100 ms of clustering per frame for the
per-candidate loop on a V100 suggests tens to hundreds of visited seeds per real frame, the
regime of the later maps. Both functions run on the same map and must return identical
instance maps and scores (checked on every map). Published car settings: threshold 0.94,
min_pixel 160.

    python benchmarks/se_clustering.py [--repeats 5] [--threads 1] [--device cpu]
"""

from __future__ import annotations

import argparse

import torch

import _harness as H
from motskit.models.spatial_embeddings.cluster import cluster
from motskit.models.spatial_embeddings.cluster_ref import cluster_reference
from motskit.models.spatial_embeddings.synthetic import synthetic_prediction

# (objects, scatter, seed, clutter): from a few clean objects to many objects with wide
# scatter (more pixels outside their proposal: more candidate seeds visited and rejected),
# then objects with false-positive speckles
CASES = [(4, 0.1, 0, 0), (8, 0.2, 1, 0), (12, 0.3, 2, 0), (16, 0.4, 3, 0), (20, 0.5, 4, 0), (30, 0.6, 5, 0),
         (8, 0.15, 18, 40), (12, 0.2, 22, 80)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--threshold", type=float, default=0.94)
    ap.add_argument("--min-pixel", type=int, default=160)
    ap.add_argument("--out", default="se_clustering")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    run = H.record(args, seed=0)
    rows = []
    for n_obj, scatter, seed, clutter in CASES:
        pred = synthetic_prediction(375, 1242, n_objects=n_obj, seed=seed, scatter=scatter,
                                    clutter=clutter).to(args.device)
        st: dict = {}
        ref = cluster_reference(pred, 2, args.threshold, args.min_pixel, stats=st)
        got = cluster(pred, 2, args.threshold, args.min_pixel)
        same = bool(torch.equal(ref[0], got[0]) and torch.equal(ref[1], got[1]))
        t = H.interleaved({"reference": lambda: cluster_reference(pred, 2, args.threshold, args.min_pixel),
                           "motskit": lambda: cluster(pred, 2, args.threshold, args.min_pixel)},
                          repeats=args.repeats, warmup=1, device=args.device)
        row = {"objects": n_obj, "scatter": scatter, "seed": seed, "clutter": clutter, "foreground_px": st["foreground"],
               "seeds_visited": st["seeds"], "instances": int(ref[1].numel()), "identical": same,
               "reference_ms_min": t.stat("reference"), "motskit_ms_min": t.stat("motskit"),
               "reference_ms_median": t.stat("reference", "median"), "motskit_ms_median": t.stat("motskit", "median"),
               "speedup_min": t.ratio("reference", "motskit"), "speedup_median": t.ratio("reference", "motskit", "median"),
               "speedup_cpu_min": t.ratio("reference", "motskit", kind="cpu"),
               "load_before": t.load_before, "load_after": t.load_after}
        rows.append(row)
        print(f"{n_obj} objects scatter {scatter} clutter {clutter}: {row['foreground_px']} px, {row['seeds_visited']} seeds, "
              f"{row['instances']} instances, identical {same}: reference {row['reference_ms_min']:.1f} ms, "
              f"motskit {row['motskit_ms_min']:.1f} ms (min), x{row['speedup_min']:.1f} (CPU time x{row['speedup_cpu_min']:.1f})",
              flush=True)
    print(H.table(["objects", "scatter", "clutter", "fg px", "seeds", "inst", "same", "ref ms", "motskit ms", "x (min)", "x (median)",
                   "x (CPU, min)"],
                  [[r["objects"], r["scatter"], r["clutter"], r["foreground_px"], r["seeds_visited"], r["instances"], r["identical"],
                    r["reference_ms_min"], r["motskit_ms_min"], r["speedup_min"], r["speedup_median"],
                    r["speedup_cpu_min"]] for r in rows]))
    path = H.write_result(args.out, rows, run)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
