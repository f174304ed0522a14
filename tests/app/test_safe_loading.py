"""Checkpoints are read as tensors and plain data only: a pickle whose __reduce__ runs code
is refused at every entry point, with an error saying so and how to override (--trust)."""

from __future__ import annotations

import shutil

import pytest

from motskit.cli.main import main


def _refused(capsys, path):
    err = capsys.readouterr().err
    assert str(path) in err and "refused" in err and "--trust" in err, err
    return err


def test_the_malicious_pickle_does_run_code_when_fully_unpickled(evil_checkpoint):
    """The fixture is really malicious: a full unpickle creates the marker (so the tests
    below, which assert it is never created, can fail)."""
    import torch

    path, marker = evil_checkpoint
    torch.load(path, weights_only=False)
    assert marker.exists()


def test_trust_flag_unpickles_with_a_warning(evil_checkpoint):
    from motskit.models.pointtrack.embedder import read_checkpoint

    path, marker = evil_checkpoint
    assert not marker.exists()
    with pytest.warns(UserWarning, match="full unpickle"):
        ck = read_checkpoint(path, trust=True)
    assert marker.exists() and ck["format"] == "motskit.pointtrack.v1"


def test_track_embedder(evil_checkpoint, tiny_checkpoints, synth_root, tmp_path, capsys):
    path, marker = evil_checkpoint
    seg, _ = tiny_checkpoints
    rc = main(["track", str(synth_root / "training" / "image_02" / "0000"), "--out", str(tmp_path / "o"),
               "--segmenter", str(seg), "--embedder", str(path), "--quiet", "--max-frames", "1"])
    assert rc == 1 and not marker.exists()
    _refused(capsys, path)
    assert not (tmp_path / "o" / "0000.txt").exists()


def test_track_segmenter(evil_checkpoint, synth_root, tmp_path, capsys):
    path, marker = evil_checkpoint
    rc = main(["track", str(synth_root / "training" / "image_02" / "0000"), "--out", str(tmp_path / "o"),
               "--segmenter", str(path), "--embedder", "none", "--quiet", "--max-frames", "1"])
    assert rc == 1 and not marker.exists()
    err = capsys.readouterr().err
    assert str(path) in err, err


def test_associate_embedder(evil_checkpoint, synth_root, tmp_path, capsys):
    path, marker = evil_checkpoint
    dets = tmp_path / "dets"
    dets.mkdir()
    shutil.copy(synth_root / "instances_txt" / "0000.txt", dets / "0000.txt")
    rc = main(["associate", "--detections", str(dets), "--out", str(tmp_path / "o"), "--quiet",
               "--images", str(synth_root), "--embedder", str(path)])
    assert rc == 1 and not marker.exists()
    _refused(capsys, path)
    assert not (tmp_path / "o" / "0000.txt").exists()


def test_demo_embedder(evil_checkpoint, tmp_path, capsys):
    path, marker = evil_checkpoint
    rc = main(["demo", "--out", str(tmp_path / "demo"), "--frames", "2", "--size", "96x64", "--quiet",
               "--embedder", str(path)])
    assert rc == 1 and not marker.exists()
    _refused(capsys, path)


def test_train_embed_resume(evil_checkpoint, synth_root, tmp_path, capsys):
    path, marker = evil_checkpoint
    out = tmp_path / "run"
    out.mkdir()
    shutil.copy(path, out / "last.pt")
    rc = main(["train", "embed", "--data", str(synth_root), "--out", str(out), "--resume", "--quiet",
               "--epochs", "1"])
    assert rc == 1 and not marker.exists()
    _refused(capsys, out / "last.pt")


def test_train_seg_resume(evil_checkpoint, synth_root, tmp_path, capsys):
    path, marker = evil_checkpoint
    out = tmp_path / "run"
    out.mkdir()
    shutil.copy(path, out / "checkpoint_last.pt")
    rc = main(["train", "seg", "--data", str(synth_root), "--out", str(out), "--resume", "--epochs", "1",
               "--no-progress"])
    assert rc == 1 and not marker.exists()
    _refused(capsys, out / "checkpoint_last.pt")


def test_associate_accepts_the_bundled_embedder(synth_root, tmp_path, capsys):
    dets = tmp_path / "dets"
    dets.mkdir()
    shutil.copy(synth_root / "instances_txt" / "0000.txt", dets / "0000.txt")
    rc = main(["associate", "--detections", str(dets), "--out", str(tmp_path / "o"), "--quiet",
               "--images", str(synth_root), "--embedder", "bundled"])
    assert rc == 0, capsys.readouterr().err
    assert (tmp_path / "o" / "0000.txt").stat().st_size > 0
