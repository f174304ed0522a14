"""Fixtures for the evaluation tests: the TrackEval oracle, the random case generator, and
helpers that build rectangle-mask sequences and write them as KITTI MOTS txt."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from motskit.data.containers import Detections, Sequence
from motskit.data.kitti_mots import format_lines

HERE = Path(__file__).resolve().parent


def _load(name: str):
    spec = importlib.util.spec_from_file_location(f"_motskit_eval_{name}", HERE / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="session")
def oracle():
    pytest.importorskip("trackeval")
    return _load("trackeval_oracle")


@pytest.fixture(scope="session")
def gen():
    return _load("mots_gen")


class Builder:
    """Sequences of rectangle masks: add(seq, t, id, cls, x0, y0, x1, y1)."""

    def __init__(self, h: int, w: int):
        self.h, self.w = h, w
        self.items: dict[str, dict[int, list]] = {}
        self.lengths: dict[str, int] = {}

    def seq(self, name: str, n: int) -> "Builder":
        self.items.setdefault(name, {})
        self.lengths[name] = n
        return self

    def add(self, seq, t, oid, cls, x0, y0, x1, y1) -> "Builder":
        m = np.zeros((self.h, self.w), bool)
        m[y0:y1, x0:x1] = True
        self.items[seq].setdefault(t, []).append((oid, cls, m))
        return self

    def sequences(self) -> dict[str, Sequence]:
        out = {}
        for name, frames in self.items.items():
            fr = {}
            for t, its in frames.items():
                fr[t] = Detections.from_bitmaps(np.stack([m for *_, m in its]), [c for _, c, _ in its],
                                                ids=[i for i, _, _ in its])
            out[name] = Sequence(name, self.h, self.w, fr, self.lengths[name])
        return out


def write_sequences(folder, seqs: dict[str, Sequence]) -> Path:
    """One <seq>.txt per sequence, lines in the order they were added (empty file if none)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    for name, s in seqs.items():
        lines = []
        for t in sorted(s.frames):
            lines += format_lines(t, s.frames[t])
        (folder / f"{name}.txt").write_text("".join(x + "\n" for x in lines))
    return folder


@pytest.fixture
def builder():
    return Builder


@pytest.fixture
def compare_with_trackeval(oracle, tmp_path):
    """Write GT/results, run TrackEval on the files, assert every number equals ours."""

    def run(gt: dict[str, Sequence], res: dict[str, Sequence], report, classes=("car", "pedestrian")):
        gdir = write_sequences(tmp_path / "gt", gt)
        rdir = write_sequences(tmp_path / "trackers" / "res", res)
        te = oracle.run_trackeval(gdir, rdir, {s: gt[s].num_frames for s in gt}, classes=classes)
        checked = 0
        for c in classes:
            for key, where in [("COMBINED_SEQ", report.combined[c])] + [(s, report.per_sequence[s][c]) for s in gt]:
                ref = oracle.flatten(te[key][c])
                for name, v in ref.items():
                    if name in where:
                        assert where[name] == v, f"{key} {c} {name}: motskit {where[name]!r} != TrackEval {v!r}"
                        checked += 1
        if len(classes) > 1:
            ref = oracle.class_mean(te["COMBINED_SEQ"], classes)
            for name, v in ref.items():
                if name in report.mean:
                    assert report.mean[name] == v, f"mean {name}: motskit {report.mean[name]!r} != TrackEval {v!r}"
                    checked += 1
        assert checked > 0
        return te

    return run


@pytest.fixture
def writer():
    """write_sequences(folder, {name: Sequence}) -> folder."""
    return write_sequences
