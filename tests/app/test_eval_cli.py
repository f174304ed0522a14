"""`motskit eval`: the table says when the mean row averages in a class without ground truth."""

from __future__ import annotations

import numpy as np

from motskit.cli.main import main
from motskit.data import kitti_mots as km
from motskit.data.containers import Detections


def _write(folder, cls):
    m = np.zeros((2, 20, 30), bool)
    m[0, 2:8, 2:9] = True
    m[1, 10:16, 12:20] = True
    frames = {t: Detections.from_bitmaps(m, [cls, cls], ids=[cls * 1000 + 1, cls * 1000 + 2]) for t in range(3)}
    km.write_txt(folder / "0000.txt", frames)


def test_mean_row_footnote_names_the_class_without_ground_truth(tmp_path, capsys):
    _write(tmp_path, 1)  # cars only
    assert main(["eval", "--gt", str(tmp_path), "--results", str(tmp_path), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "averages in pedestrian, which has no ground truth" in out and "--classes car" in out
    assert main(["eval", "--gt", str(tmp_path), "--results", str(tmp_path), "--classes", "car", "--quiet"]) == 0
    assert "no ground truth" not in capsys.readouterr().out
