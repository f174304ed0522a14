"""Generated cases compared number by number (per sequence, combined, class mean) with
TrackEval run on the same files: moving ellipses with id noise, misses, class swaps and
ignore regions; and block grids full of exact IoU-0.5 ties and ambiguous matches."""

from __future__ import annotations

import numpy as np
import pytest

from motskit.eval import evaluate, load_for_eval


def _check(oracle, gdir, rdir, lengths):
    gt, res = load_for_eval(gdir, rdir, seqmap=None) if lengths is None else _load(gdir, rdir, lengths)
    rep = evaluate(gt, res)
    te = oracle.run_trackeval(gdir, rdir, {s: gt[s].num_frames for s in gt})
    n = 0
    for c in ("car", "pedestrian"):
        for key, ours in [("COMBINED_SEQ", rep.combined[c])] + [(s, rep.per_sequence[s][c]) for s in gt]:
            for name, v in oracle.flatten(te[key][c]).items():
                if name in ours:
                    assert ours[name] == v, f"{key} {c} {name}: {ours[name]!r} != TrackEval {v!r}"
                    n += 1
    for name, v in oracle.class_mean(te["COMBINED_SEQ"]).items():
        if name in rep.mean:
            assert rep.mean[name] == v, f"mean {name}: {rep.mean[name]!r} != {v!r}"
            n += 1
    return rep, n


def _load(gdir, rdir, lengths):
    from motskit.data.kitti_mots import write_seqmap

    sm = gdir.parent / "seqmap.txt"
    write_seqmap(sm, lengths)
    return load_for_eval(gdir, rdir, seqmap=sm)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_ellipses_equal_trackeval(seed, gen, oracle, tmp_path):
    rng = np.random.default_rng(seed)
    seqs = {f"{s:04d}": gen.generate_sequence(rng, 25, 48, 96, n_objects=7, n_ignore=1, jitter=2.5,
                                              p_miss=0.15, p_switch=0.08, p_class_swap=0.05, fp_rate=0.6)
            for s in range(2)}
    gdir, rdir = gen.write_case(tmp_path, seqs)
    rep, n = _check(oracle, gdir, rdir, {s: 25 for s in seqs})
    assert n > 200
    # the case is not trivial: errors of every kind occur
    c = rep.combined["car"]
    assert c["TP"] > 0 and c["FP"] > 0 and c["FN"] > 0


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_block_grid_ties_equal_trackeval(seed, gen, oracle, tmp_path):
    rng = np.random.default_rng(100 + seed)
    seqs = {}
    for s in range(2):
        g, r, _ = gen.generate_grid_sequence(rng, 12)
        seqs[f"{s:04d}"] = (g, r)
    gdir, rdir = gen.write_case(tmp_path, seqs)
    rep, n = _check(oracle, gdir, rdir, {s: 12 for s in seqs})
    assert n > 200
    assert rep.combined["car"]["IDS"] + rep.combined["pedestrian"]["IDS"] > 0
