"""Tracker config loading/presets and the `motskit associate` command."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from motskit.cli.main import main
from motskit.data import kitti_mots
from motskit.data import masks as mk
from motskit.tracking import PRESETS, load_tracker_config
from motskit.tracking.config import preset_yaml

REPO = Path(__file__).resolve().parents[2]
H, W = 40, 80


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_preset_yaml_files_mirror_code(name):
    path = REPO / "configs" / f"tracker_{name}.yaml"
    assert path.read_text() == preset_yaml(name)
    assert load_tracker_config(path) == load_tracker_config(name)


def test_yaml_with_preset_base_and_errors(tmp_path):
    y = tmp_path / "t.yaml"
    y.write_text("preset: paper\nlifecycle:\n  keep_alive: 7\n")
    c = load_tracker_config(y)
    paper = load_tracker_config("paper")
    assert c.lifecycle.keep_alive == 7 and c.gate == paper.gate and c.pedestrian == paper.pedestrian
    y.write_text("gate:\n  no_such_key: 1\n")
    with pytest.raises(ValueError, match="no_such_key"):
        load_tracker_config(y)
    with pytest.raises(ValueError, match="neither a tracker preset"):
        load_tracker_config("nonexistent_preset")
    y.write_text("lifecycle:\n  min_hits: 0\n")
    with pytest.raises(ValueError, match="min_hits"):
        load_tracker_config(y)


def _line(t, cls, m, score=None):
    r = mk.encode(m)[0]
    s = f"{t} 0 {cls} {H} {W} {r['counts']}"
    return s + (f" {score}" if score is not None else "")


def _sq(x, y, s=8):
    m = np.zeros((H, W), dtype=bool)
    m[y:y + s, x:x + s] = True
    return m


def test_associate_cli(tmp_path, capsys):
    det = tmp_path / "det"
    det.mkdir()
    lines = []
    for t in range(6):
        if t == 3:
            continue  # a missed frame
        lines.append(_line(t, 1, _sq(5 + 3 * t, 10), 0.9))
        # an overlapping, weaker pedestrian detection each frame (ids column ignored)
        lines.append(_line(t, 2, _sq(60, 20 + (t % 2)) | _sq(8 + 3 * t, 12, 4), 0.6))
    (det / "0000.txt").write_text("\n".join(lines) + "\n")
    (det / "0001.txt").write_text("")
    out = tmp_path / "out"
    assert main(["associate", "--detections", str(det), "--out", str(out), "--preset", "default", "--quiet"]) == 0
    assert sorted(p.name for p in out.glob("*.txt")) == ["0000.txt", "0001.txt"]
    assert (out / "0001.txt").read_text() == ""
    assert (out / "associate_run.json").exists()
    seq = kitti_mots.read_txt(out / "0000.txt")  # validates: disjoint masks, unique ids
    assert sorted(seq.frames) == [0, 1, 2, 4, 5]
    for t, d in seq.frames.items():
        assert sorted(d.ids.tolist()) == [1001, 2001]
    assert "associated 2 sequences" in capsys.readouterr().out


def test_associate_cli_bad_input_names_file_and_line(tmp_path, capsys):
    det = tmp_path / "det"
    det.mkdir()
    (det / "0000.txt").write_text(_line(0, 1, _sq(5, 5), 0.9) + "\n" + f"1 0 1 {H} {W} garbage!!\n")
    out = tmp_path / "out"
    assert main(["associate", "--detections", str(det), "--out", str(out), "--quiet"]) == 1
    err = capsys.readouterr().err
    assert "0000.txt" in err and "line 2" in err
    assert not out.exists() or not list(out.glob("*.txt"))
    assert main(["associate", "--detections", str(det), "--out", str(out), "--images", str(tmp_path)]) == 1
    assert "--images and --embedder go together" in capsys.readouterr().err


def test_associate_dir_with_embedder_reseeds_per_sequence(tmp_path):
    """A stand-in embedder (embed + reset) sees each frame's image and detections; its
    embeddings drive the association; it is re-seeded per sequence."""
    from motskit.app.associate import associate_dir
    import cv2

    det, img = tmp_path / "det", tmp_path / "img"
    det.mkdir()
    for seq in ("0000", "0001"):
        # two cars that vanish for 4 frames and come back at each other's place
        lines = [_line(0, 1, _sq(5, 10), 0.9), _line(0, 1, _sq(60, 10), 0.9),
                 _line(5, 1, _sq(60, 10), 0.9), _line(5, 1, _sq(5, 10), 0.9)]
        (det / f"{seq}.txt").write_text("\n".join(lines) + "\n")
        (img / seq).mkdir(parents=True)
        for t in range(6):
            cv2.imwrite(str(img / seq / f"{t:06d}.png"), np.full((H, W, 3), t, np.uint8))

    class Fake:
        def __init__(self):
            self.calls, self.resets = [], []

        def reset(self, seed):
            self.resets.append(seed)

        def embed(self, image, dets):
            self.calls.append((int(image[0, 0, 0]), len(dets)))
            # the first listed detection is always the first car (at t=5 it is at x=60)
            return np.array([[0.0, 0.0], [5.0, 0.0]], np.float32)

    fake = Fake()
    out = tmp_path / "out"
    associate_dir(det, out, load_tracker_config("pointtrack"), images=img, embedder=fake, progress=False, seed=7)
    assert fake.resets == [7, 7]
    assert fake.calls == [(0, 2), (5, 2)] * 2
    seq = kitti_mots.read_txt(out / "0000.txt")
    # at t=5 the car at x=60 carries the first car's embedding: it keeps id 1001
    cx = [float(seq.frames[5].centres[k, 0]) for k in range(2)]
    got = dict(zip(seq.frames[5].ids.tolist(), cx))
    assert got[1001] > 40 and got[1002] < 20
