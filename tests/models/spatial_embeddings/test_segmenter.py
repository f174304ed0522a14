"""load_segmenter for both kinds, and the SE segmenter's predict path."""

import numpy as np
import pytest
import torch

from motskit.models import SOLOv2Segmenter, load_segmenter
from motskit.models.spatial_embeddings import BranchedERFNet, SEConfig, SESegmenter, save_se_checkpoint
from motskit.pipeline import bundled_weights
from tests.models.spatial_embeddings.test_cluster import make_map, rect, unit


class FixedMap(torch.nn.Module):
    """Stands in for the network: returns a given raw map, edge-padded to the input size."""

    def __init__(self, raw):
        super().__init__()
        self.raw = raw
        self.p = torch.nn.Parameter(torch.zeros(1))

    def forward(self, x):
        b, _, h, w = x.shape
        r = self.raw
        out = torch.full((b, r.shape[0], h, w), -9.0)
        out[:, :, :r.shape[1], :r.shape[2]] = r
        return out


def test_load_segmenter_solov2_bundled():
    seg = load_segmenter(bundled_weights("solov2"), "cpu")
    assert isinstance(seg, SOLOv2Segmenter) and seg.kind == "solov2"
    assert seg.classes == ("car", "pedestrian") and seg.device == torch.device("cpu")
    dets = seg.predict([np.zeros((48, 96, 3), np.uint8)], min_score=0.3)
    assert len(dets) == 1 and dets[0].height == 48 and np.all(dets[0].scores >= 0.3)


def test_load_segmenter_se_roundtrip(tmp_path):
    torch.manual_seed(0)
    cfg = SEConfig(classes=("car", "pedestrian"), pad_to=None)
    net = BranchedERFNet(cfg.outputs)
    p = save_se_checkpoint(net, cfg, tmp_path / "se.pt")
    seg = load_segmenter(p, "cpu")
    assert isinstance(seg, SESegmenter) and seg.kind == "spatial_embeddings"
    assert seg.classes == ("car", "pedestrian")
    x = torch.rand(1, 3, 16, 24)
    with torch.no_grad():
        assert torch.equal(seg.network(x), net.eval()(x))
    assert seg.raw([np.zeros((12, 21, 3), np.uint8)])[0].shape == (6, 12, 21)


def test_load_segmenter_rejects(tmp_path):
    with pytest.raises(FileNotFoundError):
        load_segmenter(tmp_path / "none.pt")
    torch.save({"format": "motskit.pointtrack.v1", "state_dict": {}}, tmp_path / "emb.pt")
    with pytest.raises(ValueError, match="embedder"):
        load_segmenter(tmp_path / "emb.pt")
    torch.save({"weights": 1}, tmp_path / "x.pt")
    with pytest.raises(ValueError, match="not a motskit segmenter"):
        load_segmenter(tmp_path / "x.pt")
    (tmp_path / "bad.pt").write_bytes(b"nonsense")
    with pytest.raises(ValueError, match="not a readable"):
        load_segmenter(tmp_path / "bad.pt")


def test_se_predict_detections():
    h, w = 24, 48
    a, b = rect(2, 12, 2, 20), rect(10, 22, 26, 46)
    raw = make_map([(a, (unit(10), 7 / 1023), unit(3), 0.97), (b, (unit(36), 16 / 1023), unit(3), 0.99)])
    seg = SESegmenter(FixedMap(raw), SEConfig(pad_to=None, min_pixel=50))
    img = np.zeros((h, w, 3), np.uint8)
    det = seg.predict([img, img])[1]
    assert len(det) == 2 and det.classes.tolist() == [1, 1]
    assert det.scores.tolist() == pytest.approx([0.99, 0.97], abs=1e-6)
    assert np.array_equal(det.get_bitmaps()[0], b) and np.array_equal(det.get_bitmaps()[1], a)
    assert len(seg.predict([img], min_score=0.98)[0]) == 1


def test_eval_seg_takes_an_se_checkpoint(tmp_path, capsys):
    from motskit.cli.main import main
    from tests.models.solov2.conftest import write_toy_kitti

    root = write_toy_kitti(tmp_path / "toy", {"0000": 2}, (64, 96), 0, {"val": ["0000"]})
    torch.manual_seed(0)
    cfg = SEConfig(classes=("car", "pedestrian"), pad_to=None)
    p = save_se_checkpoint(BranchedERFNet(cfg.outputs), cfg, tmp_path / "se.pt")
    assert main(["eval-seg", "--weights", str(p), "--data", str(root), "--split", "val",
                 "--json", str(tmp_path / "r.json")]) == 0
    out = capsys.readouterr().out
    assert "frames: 2  gt instances: 4" in out and out.strip().splitlines()[-1].startswith("AP50: ")
    assert main(["eval-seg", "--weights", str(p), "--data", str(root), "--test-size", "96x64"]) == 1
    assert "SOLOv2 checkpoints only" in capsys.readouterr().err


def test_more_than_255_instances_to_detections():
    # an untrained SE net emits hundreds of instances per frame; pycocotools 2.0.11's area()
    # raises OverflowError on more than 255 RLEs (motskit.data.masks.rle_area works in chunks)
    from motskit.models.spatial_embeddings.segmenter import instances_to_detections

    imap = torch.zeros(30, 40, dtype=torch.int64)
    imap.view(-1)[:300] = torch.arange(1, 301)  # 300 one-pixel instances
    imap.view(-1)[300:310] = 7  # instance 7 gets 10 more pixels
    det = instances_to_detections([(imap, torch.linspace(0.99, 0.5, 300))], ("car",), 0.0, True)
    expected = np.ones(300, dtype=np.int64)
    expected[6] = 11
    assert len(det) == 300 and det.areas.tolist() == expected.tolist()  # by descending score = id order
