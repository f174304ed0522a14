"""`motskit train seg --model spatial-embeddings` on a tiny KITTI MOTS layout, on the CPU:
checkpoints, metrics, resume identical to an uninterrupted run, the CLI."""

import csv

import pytest
import torch

from motskit.cli.main import main
from motskit.models import load_segmenter
from motskit.models.solov2.transforms import AugmentConfig
from motskit.models.spatial_embeddings.train import SETrainConfig, train
from tests.models.solov2.conftest import write_toy_kitti


def tiny(**kw):
    base = dict(augment=AugmentConfig(short_sizes=(48,), max_long=72), batch_size=2, epochs=2, lr=1e-3,
                warmup_iters=1, log_every=1, seed=2, lr_schedule="step", lr_steps=(1,))
    base.update(kw)
    return SETrainConfig(**base)


def test_train_resume_identical_and_loadable(tmp_path):
    torch.set_num_threads(1)
    root = write_toy_kitti(tmp_path / "toy", {"0000": 4, "0001": 2}, (64, 96), 0,
                           {"train": ["0000"], "val": ["0001"]})
    full = train(tiny(), root, tmp_path / "full", progress=False)
    assert full["iterations"] == 4 and full["epochs"] == 2
    rows = list(csv.DictReader(open(tmp_path / "full" / "metrics.csv")))
    assert [int(r["iteration"]) for r in rows] == [1, 2, 3, 4]
    assert all(float(r["instance"]) > 0 and float(r["seed"]) > 0 for r in rows)
    seg = load_segmenter(full["checkpoint"])
    assert seg.kind == "spatial_embeddings" and seg.classes == ("car", "pedestrian") and seg.config.pad_to is None
    train(tiny(epochs=1), root, tmp_path / "part", progress=False)
    res = train(tiny(), root, tmp_path / "part", resume=True, progress=False)
    assert res["iterations"] == 4
    a = torch.load(tmp_path / "full" / "model_final.pt", weights_only=True)["model"]
    b = torch.load(tmp_path / "part" / "model_final.pt", weights_only=True)["model"]
    for k in a:
        assert torch.equal(a[k], b[k]), k
    with pytest.raises(ValueError, match="another training config"):
        train(tiny(lr=0.5), root, tmp_path / "part", resume=True, progress=False)


def test_cli_train_seg_spatial_embeddings(tmp_path, capsys):
    torch.set_num_threads(1)
    root = write_toy_kitti(tmp_path / "toy", {"0000": 2}, (64, 96), 1, {"train": ["0000"]})
    cfg = tmp_path / "se.yaml"
    cfg.write_text("augment: {short_sizes: [48], max_long: 72}\nbatch_size: 2\nepochs: 1\nwarmup_iters: 1\n"
                   "model: {classes: [car, pedestrian], pad_to: null}\n")
    assert main(["train", "seg", "--model", "spatial-embeddings", "--data", str(root), "--config", str(cfg),
                 "--out", str(tmp_path / "run"), "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "trained 1 epochs, 1 iterations" in out and (tmp_path / "run" / "model_final.pt").is_file()


def test_network_loss_and_clustering_learn_one_frame():
    """End to end from scratch: 120 Adam steps of the loss on one frame with a car and a
    pedestrian, then `predict` finds both, each with its class and mask IoU >= 0.9 (a sign,
    channel or target slip in the loss or the clustering stops this)."""
    import numpy as np

    from motskit.models.spatial_embeddings.config import SEConfig
    from motskit.models.spatial_embeddings.loss import make_target, se_loss
    from motskit.models.spatial_embeddings.network import BranchedERFNet
    from motskit.models.spatial_embeddings.segmenter import SESegmenter
    from motskit.models.spatial_embeddings.train import network_input

    torch.manual_seed(0)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        h, w = 64, 128
        img = np.full((h, w, 3), 90, np.uint8)
        masks = np.zeros((2, h, w), bool)
        masks[0, 20:44, 10:50] = True
        masks[1, 12:52, 80:96] = True
        img[masks[0]], img[masks[1]] = (40, 40, 200), (200, 160, 30)
        cfg = SEConfig(classes=("car", "pedestrian"), pad_to=None, threshold=0.9, min_pixel=20)
        net = BranchedERFNet(cfg.outputs)
        net.init_output(cfg.n_sigma)
        net.encoder.output_conv.requires_grad_(False)
        x = network_input(torch.from_numpy(np.ascontiguousarray(img[:, :, ::-1].transpose(2, 0, 1)))[None], [(h, w)])
        target = make_target(masks, np.array([1, 2]), (1, 2))
        opt = torch.optim.Adam([p for p in net.parameters() if p.requires_grad], lr=2e-3)
        losses = []
        for _ in range(120):
            loss = se_loss(net(x), [target], cfg.n_sigma)
            opt.zero_grad()
            loss.backward()
            opt.step()
            losses.append(loss.item())
        net.eval()
        with torch.no_grad():
            det = SESegmenter(net, cfg).predict([img])[0]
    finally:
        torch.set_num_threads(threads)
    assert losses[-1] < 0.25 * losses[0]
    bm = det.get_bitmaps()
    for k, cls in enumerate((1, 2)):
        iou = [(bm[j] & masks[k]).sum() / (bm[j] | masks[k]).sum() for j in range(len(det)) if det.classes[j] == cls]
        assert max(iou, default=0.0) >= 0.9, (cls, iou)
