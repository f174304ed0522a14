"""Bad input is refused before any model is loaded or frame processed, with an error that
names the option, file or frame; nothing is left behind as if complete."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from motskit.cli.main import main

# a segmenter that does not exist: a check that runs first gives its own error, not this one
NO_MODEL = ["--segmenter", "/nonexistent/seg.pt", "--embedder", "none", "--quiet"]


def _frames(folder: Path, sizes) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(0)
    for k, (h, w) in enumerate(sizes):
        cv2.imwrite(str(folder / f"{k:06d}.png"), rng.integers(0, 255, (h, w, 3), dtype=np.uint8))
    return folder


def _video(path: Path, n=30, fps=25.0, size=(48, 64)) -> Path:
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, (size[1], size[0]))
    rng = np.random.default_rng(0)
    for _ in range(n):
        w.write(rng.integers(0, 255, (*size, 3), dtype=np.uint8))
    w.release()
    return path


def _err(capsys) -> str:
    return capsys.readouterr().err


@pytest.fixture
def frames(tmp_path):
    return _frames(tmp_path / "frames", [(48, 64)] * 3)


def test_out_is_an_existing_file(frames, tmp_path, capsys):
    f = tmp_path / "taken"
    f.write_text("keep me")
    assert main(["track", str(frames), "--out", str(f), *NO_MODEL]) == 1
    assert "exists and is not a folder" in _err(capsys) and f.read_text() == "keep me"
    assert main(["associate", "--detections", str(frames), "--out", str(f), "--quiet"]) == 1
    assert "exists and is not a folder" in _err(capsys) and f.read_text() == "keep me"


def test_out_not_writable(frames, capsys):
    # /proc refuses new folders even to root (chmod does not stop root)
    assert main(["track", str(frames), "--out", "/proc/motskit-out", *NO_MODEL]) == 1
    assert "/proc/motskit-out: cannot write there" in _err(capsys)


def test_eval_json_is_a_folder(tmp_path, capsys):
    gt = tmp_path / "gt"
    gt.mkdir()
    (gt / "0000.txt").write_text("")
    assert main(["eval", "--gt", str(gt), "--results", str(gt), "--json", str(tmp_path), "--quiet"]) == 1
    err = _err(capsys)
    assert "--json" in err and "is a folder" in err


@pytest.mark.parametrize("device, words", [("gpu", "not a device"), ("cuda:0", "CUDA is not available")])
def test_device_message(frames, tmp_path, capsys, device, words):
    import torch

    if device.startswith("cuda") and torch.cuda.is_available():
        pytest.skip("this machine has CUDA")
    assert main(["track", str(frames), "--out", str(tmp_path / "o"), "--device", device, *NO_MODEL]) == 1
    err = _err(capsys)
    assert "--device" in err and words in err, err
    assert not (tmp_path / "o").exists()  # refused before anything was created


def test_mixed_frame_sizes_found_before_work(tmp_path, capsys):
    d = _frames(tmp_path / "mixed", [(48, 64), (48, 64), (40, 64)])
    assert main(["track", str(d), "--out", str(tmp_path / "o"), *NO_MODEL]) == 1
    assert not (tmp_path / "o").exists()
    err = _err(capsys)
    assert "000002.png" in err and "frame 2" in err and "differs from the first frame" in err, err


@pytest.mark.parametrize("value", ["0", "-2"])
def test_max_frames_must_be_positive(frames, tmp_path, capsys, value):
    assert main(["track", str(frames), "--out", str(tmp_path / "o"), "--max-frames", value, *NO_MODEL]) == 1
    assert f"--max-frames {value}: must be a whole number >= 1" in _err(capsys)


def test_min_score_in_range(frames, tmp_path, capsys):
    assert main(["track", str(frames), "--out", str(tmp_path / "o"), "--min-score", "2", *NO_MODEL]) == 1
    assert "--min-score 2.0: must be in [0.0, 1.0]" in _err(capsys)


def test_unreadable_video(tmp_path, capsys):
    v = _video(tmp_path / "v.avi")
    bad = tmp_path / "bad.mp4"
    bad.write_bytes(v.read_bytes()[:100])
    assert main(["track", str(bad), "--out", str(tmp_path / "o"), *NO_MODEL]) == 1
    assert "bad.mp4" in _err(capsys)


def test_truncated_video_warns_and_records_it(tmp_path, capsys, tiny_checkpoints):
    seg, _ = tiny_checkpoints
    v = _video(tmp_path / "v.avi", n=12, fps=25.0)
    cut = tmp_path / "cut.avi"
    cut.write_bytes(v.read_bytes()[: v.stat().st_size // 2])
    out = tmp_path / "o"
    # min score 1: the untrained segmenter's masks are dropped (fast); the frames are still read
    assert main(["track", str(cut), "--out", str(out), "--segmenter", str(seg), "--embedder", "none",
                 "--quiet", "--min-score", "1"]) == 0
    captured = capsys.readouterr()
    rec = json.loads((out / "run.json").read_text())
    seq = rec["sequences"]["cut"]
    assert seq["frames_expected"] == 12 and 0 < seq["frames_read"] < 12
    msg = f"video ended after {seq['frames_read']} of 12 frames"
    assert any(msg in w for w in rec["warnings"]) and msg in captured.err
    # the overlay plays at the source's frame rate
    cap = cv2.VideoCapture(str(out / "cut_overlay.mp4"))
    assert cap.get(cv2.CAP_PROP_FPS) == pytest.approx(25.0)
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == seq["frames_read"]
    cap.release()


def test_synth_overwrite_refuses_a_folder_it_did_not_write(tmp_path, capsys):
    d = tmp_path / "mine"
    d.mkdir()
    (d / "thesis.tex").write_text("precious")
    args = ["synth", "--out", str(d), "--sequences", "1", "--frames", "2", "--size", "64x48", "--quiet",
            "--overwrite"]
    assert main(args) == 1
    assert "not written by motskit synth" in _err(capsys) and (d / "thesis.tex").read_text() == "precious"
    out = tmp_path / "synth"
    assert main([*args[:2], str(out), *args[3:]]) == 0
    assert (out / ".motskit-synth").is_file()
    assert main([*args[:2], str(out), *args[3:]]) == 0  # its own output may be replaced


def test_live_source_that_does_not_open(tmp_path, capsys):
    assert main(["track", "rtsp://127.0.0.1:9/none", "--out", str(tmp_path / "o"), *NO_MODEL]) == 1
    assert "cannot open stream" in _err(capsys)
