"""Fixtures of the application-layer tests: a small synthetic KITTI MOTS root, tiny
checkpoints, and a malicious pickle."""

from __future__ import annotations

import pytest

from motskit.data.synth import SynthConfig, generate


@pytest.fixture(scope="session")
def synth_root(tmp_path_factory):
    root = tmp_path_factory.mktemp("synth") / "data"
    generate(root, SynthConfig(width=160, height=64, frames=6, sequences=2, seed=3, val_fraction=0.5),
             progress=False)
    return root


@pytest.fixture(scope="session")
def tiny_checkpoints(tmp_path_factory):
    """(segmenter, embedder) checkpoints of untrained tiny models."""
    import torch

    from motskit.models.pointtrack import EmbedderConfig, save_checkpoint
    from motskit.models.pointtrack.embedder import build_model
    from motskit.models.solov2 import SOLOv2, preset, save_segmenter

    d = tmp_path_factory.mktemp("ckpt")
    torch.manual_seed(0)
    seg = save_segmenter(SOLOv2(preset("tiny", test_scale=(160, 64))), d / "seg.pt")
    ecfg = EmbedderConfig()
    emb = save_checkpoint(d / "emb.pt", build_model(ecfg), ecfg)
    return seg, emb


class Evil:
    """Unpickling this creates the file `path` (what a malicious checkpoint would do with
    os.system)."""

    def __init__(self, path):
        self.path = str(path)

    def __reduce__(self):
        return (open, (self.path, "w"))


@pytest.fixture
def evil_checkpoint(tmp_path):
    """(path of a checkpoint whose unpickling creates `marker`, marker)."""
    import torch

    marker = tmp_path / "MARKER_code_ran"
    path = tmp_path / "evil.pt"
    torch.save({"format": "motskit.pointtrack.v1", "model": {}, "config": {}, "payload": Evil(marker)}, path)
    assert not marker.exists()
    return path, marker
