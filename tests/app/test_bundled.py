"""The bundled checkpoints record their training data, and `track` says in one line that
they were trained on synthetic data only (and not for a checkpoint without that record)."""

from __future__ import annotations

import cv2
import numpy as np

from motskit.app.checkpoints import synthetic_note, training_data
from motskit.cli.main import main
from motskit.pipeline import bundled_weights


def test_bundled_checkpoints_record_synthetic_training_data():
    for kind in ("solov2", "pointtrack"):
        rec = training_data(bundled_weights(kind))
        assert rec["kind"] == "synthetic" and "motskit synth" in rec["command"]


def test_track_prints_the_synthetic_note_once_for_bundled_weights(tmp_path, capsys, tiny_checkpoints):
    d = tmp_path / "f"
    d.mkdir()
    cv2.imwrite(str(d / "000000.png"), np.zeros((48, 64, 3), np.uint8))
    assert main(["track", str(d), "--out", str(tmp_path / "o"), "--quiet", "--embedder", "none",
                 "--outputs", "txt"]) == 0
    out = capsys.readouterr().out
    notes = [ln for ln in out.splitlines() if "trained on synthetic data only" in ln]
    assert len(notes) == 1 and "segmenter" in notes[0] and "motskit train" in notes[0]
    seg, emb = tiny_checkpoints
    assert synthetic_note({"segmenter": seg, "embedder": emb}) is None
    assert main(["track", str(d), "--out", str(tmp_path / "o2"), "--quiet", "--segmenter", str(seg),
                 "--embedder", str(emb), "--outputs", "txt"]) == 0
    assert "synthetic data only" not in capsys.readouterr().out
