"""Training loop: checkpoints, metrics log, run record, schedule, resume determinism, CLI."""

import csv
import json

import pytest
import torch

from motskit.cli.main import main
from motskit.models.solov2.checkpoint import load_segmenter
from motskit.models.solov2.train import TrainSegConfig, lr_factor, train
from motskit.models.solov2.transforms import AugmentConfig


def tiny_cfg(**kw):
    base = dict(model_preset="tiny", model={"test_scale": [96, 64]},
                augment=AugmentConfig(short_sizes=(64, 96), max_long=144), batch_size=2, epochs=2,
                lr=0.01, warmup_iters=2, lr_steps=(1,), log_every=1, seed=3)
    base.update(kw)
    return TrainSegConfig(**base)


def test_lr_schedule():
    cfg = TrainSegConfig(lr=0.1, warmup_iters=10, warmup_ratio=0.01, lr_steps=(2, 3), lr_gamma=0.1)
    assert lr_factor(0, 100, cfg) == pytest.approx(0.01)
    assert lr_factor(5, 100, cfg) == pytest.approx(0.01 + 0.99 * 0.5)
    assert lr_factor(10, 100, cfg) == pytest.approx(1.0)
    assert lr_factor(199, 100, cfg) == pytest.approx(1.0)
    assert lr_factor(200, 100, cfg) == pytest.approx(0.1)
    assert lr_factor(300, 100, cfg) == pytest.approx(0.01)


def test_train_writes_checkpoints_and_resumes_identically(toy_kitti, tmp_path):
    torch.set_num_threads(1)
    root = toy_kitti(seqs={"0000": 4, "0001": 2}, splits={"train": ["0000"], "val": ["0001"]})
    full = train(tiny_cfg(), root, tmp_path / "full", progress=False)
    assert full["iterations"] == 4 and full["epochs"] == 2
    ck = torch.load(full["checkpoint"], weights_only=True)
    assert ck["classes"] == ["car", "pedestrian"] and ck["motskit_version"]
    assert ck["config"]["backbone_width"] == 16
    model = load_segmenter(full["checkpoint"])
    assert model.config.test_scale == (96, 64)
    rows = list(csv.DictReader(open(tmp_path / "full" / "metrics.csv")))
    assert [int(r["iteration"]) for r in rows] == [1, 2, 3, 4]
    # warmup over 2 iterations from 0.01 * lr, x0.1 after epoch 1 (2 iterations)
    assert [float(r["lr"]) for r in rows] == pytest.approx([0.00505, 0.001, 0.001, 0.001])
    assert all(float(r["num_pos"]) > 0 for r in rows)
    rec = json.loads((tmp_path / "full" / "run.json").read_text())
    assert rec["seed"] == 3 and rec["config"]["train"]["epochs"] == 2 and rec["frames"] == 4

    # one epoch, then resume for the second: same weights as the uninterrupted run
    train(tiny_cfg(epochs=1), root, tmp_path / "part", progress=False)
    res = train(tiny_cfg(), root, tmp_path / "part", resume=True, progress=False)
    assert res["iterations"] == 4
    a = torch.load(tmp_path / "full" / "model_final.pt", weights_only=True)["model"]
    b = torch.load(tmp_path / "part" / "model_final.pt", weights_only=True)["model"]
    assert a.keys() == b.keys()
    for k in a:
        assert torch.equal(a[k], b[k]), k
    rows = list(csv.DictReader(open(tmp_path / "part" / "metrics.csv")))
    assert [int(r["iteration"]) for r in rows] == [1, 2, 3, 4]
    with pytest.raises(ValueError, match="another training config"):
        train(tiny_cfg(lr=0.5), root, tmp_path / "part", resume=True, progress=False)


def test_train_seg_cli(toy_kitti, tmp_path, capsys):
    torch.set_num_threads(1)
    root = toy_kitti(seqs={"0000": 2, "0001": 2}, splits={"train": ["0000"], "val": ["0001"]})
    cfg = tmp_path / "r.yaml"
    cfg.write_text("model_preset: tiny\nmodel: {test_scale: [96, 64]}\n"
                   "augment: {short_sizes: [64], max_long: 96}\nbatch_size: 1\nepochs: 1\nwarmup_iters: 1\n")
    assert main(["train", "seg", "--data", str(root), "--config", str(cfg), "--out", str(tmp_path / "o"),
                 "--no-progress"]) == 0
    assert "trained 1 epochs, 2 iterations" in capsys.readouterr().out
    assert (tmp_path / "o" / "model_final.pt").exists() and (tmp_path / "o" / "checkpoint_last.pt").exists()
    cfg.write_text("nosuchkey: 1\n")
    assert main(["train", "seg", "--data", str(root), "--config", str(cfg), "--out", str(tmp_path / "o")]) == 1
    assert "unknown key(s) ['nosuchkey']" in capsys.readouterr().err


def test_max_minutes_stops_after_the_step_and_saves(toy_kitti, tmp_path):
    torch.set_num_threads(1)
    root = toy_kitti(seqs={"0000": 4}, splits={"train": ["0000"]})
    res = train(tiny_cfg(max_minutes=0.0, cpu_bf16=True), root, tmp_path / "t", progress=False)
    assert res["iterations"] == 1 and res["epochs"] == 1
    assert load_segmenter(res["checkpoint"]).config.backbone == "resnet18"


def test_cosine_schedule_by_iterations_and_by_progress():
    import math
    cfg = TrainSegConfig(lr_schedule="cosine", min_lr_ratio=0.1, warmup_iters=4, warmup_ratio=0.5,
                         epochs=2, max_iters=None)
    # 2 epochs x 50 iterations = 100 planned; factor = 0.1 + 0.9 * (1 + cos(pi * it / 100)) / 2
    assert lr_factor(0, 50, cfg) == pytest.approx(0.5)                 # warmup start x cosine(0) = 1
    assert lr_factor(2, 50, cfg) == pytest.approx(0.75 * (0.1 + 0.45 * (1 + math.cos(math.pi * 0.02))))
    assert lr_factor(50, 50, cfg) == pytest.approx(0.55)               # half way: 0.1 + 0.9 / 2
    assert lr_factor(100, 50, cfg) == pytest.approx(0.1)
    assert lr_factor(500, 50, cfg) == pytest.approx(0.1)               # clipped after the end
    cfg_it = TrainSegConfig(lr_schedule="cosine", warmup_iters=0, epochs=10, max_iters=20)
    assert lr_factor(10, 50, cfg_it) == pytest.approx(0.5)             # max_iters caps the plan
    # an explicit progress (the wall-clock fraction) overrides the iteration count
    assert lr_factor(10, 50, cfg_it, progress=0.25) == pytest.approx((1 + math.cos(math.pi / 4)) / 2)


def test_bad_schedule_options_are_refused(toy_kitti, tmp_path):
    root = toy_kitti(seqs={"0000": 2}, splits={"train": ["0000"]})
    with pytest.raises(ValueError, match="optimizer must be"):
        train(tiny_cfg(optimizer="adam"), root, tmp_path / "a", progress=False)
    with pytest.raises(ValueError, match="needs max_minutes"):
        train(tiny_cfg(lr_schedule="cosine", schedule_clock="time"), root, tmp_path / "b", progress=False)


def test_adamw_time_cosine_trains_and_lr_follows_the_clock(toy_kitti, tmp_path):
    torch.set_num_threads(1)
    root = toy_kitti(seqs={"0000": 4}, splits={"train": ["0000"]})
    cfg = tiny_cfg(optimizer="adamw", lr=0.002, weight_decay=0.05, lr_schedule="cosine",
                   schedule_clock="time", max_minutes=60.0, warmup_iters=0)
    res = train(cfg, root, tmp_path / "t", progress=False)
    assert res["iterations"] == 4
    st = torch.load(tmp_path / "t" / "checkpoint_last.pt", weights_only=False)
    assert st["optimizer"]["param_groups"][0]["weight_decay"] == 0.05 and "exp_avg" in next(iter(st["optimizer"]["state"].values()))
    # a few seconds of a 60-minute budget: the lr is still within 0.1% of its peak, not decayed per iteration
    rows = list(csv.DictReader(open(tmp_path / "t" / "metrics.csv")))
    assert 0.999 * 0.002 < float(rows[-1]["lr"]) <= 0.002
    assert 0 < st["elapsed"] < 600


@pytest.mark.parametrize("name", ["train_seg_synth.yaml", "train_seg_kins.yaml"])
def test_committed_recipes_load_and_pass_the_schedule_checks(name):
    from pathlib import Path

    from motskit.config import load
    from motskit.models.solov2.train import check_schedule, model_config

    path = Path(__file__).resolve().parents[3] / "configs" / name
    cfg = load(TrainSegConfig, str(path))
    check_schedule(cfg)
    assert model_config(cfg).num_classes == 2
    if name == "train_seg_synth.yaml":  # the bundled recipe: AdamW, cosine over a wall-clock budget under 30 min
        assert cfg.optimizer == "adamw" and cfg.schedule_clock == "time" and cfg.max_minutes <= 30


def test_resume_accepts_a_state_written_before_the_optimiser_options(toy_kitti, tmp_path):
    torch.set_num_threads(1)
    root = toy_kitti(seqs={"0000": 4}, splits={"train": ["0000"]})
    train(tiny_cfg(epochs=1), root, tmp_path / "r", progress=False)
    path = tmp_path / "r" / "checkpoint_last.pt"
    st = torch.load(path, weights_only=False)
    for k in ("optimizer", "betas", "lr_schedule", "schedule_clock", "min_lr_ratio"):
        del st["train_config"][k]   # an older state: these keys did not exist, i.e. their defaults
    del st["elapsed"]
    torch.save(st, path)
    assert train(tiny_cfg(), root, tmp_path / "r", resume=True, progress=False)["iterations"] == 4
    with pytest.raises(ValueError, match="another training config"):  # a non-default value is still a change
        train(tiny_cfg(optimizer="adamw"), root, tmp_path / "r", resume=True, progress=False)


def test_augment_final_takes_over_after_its_fraction_of_the_run(toy_kitti, tmp_path, monkeypatch, capsys):
    import motskit.models.solov2.train as T
    from motskit.config import from_dict

    torch.set_num_threads(1)
    root = toy_kitti(seqs={"0000": 2, "0001": 2}, splits={"train": ["0000"], "val": ["0001"]})
    shapes = []

    class Recording(T.CollateWithTargets):
        def __call__(self, samples):
            b = super().__call__(samples)
            shapes.append(tuple(b["images"].shape[-2:]))
            return b

    monkeypatch.setattr(T, "CollateWithTargets", Recording)
    # a recipe as YAML gives it: augment_final as a dict; 4 epochs of 2 iterations, the
    # epochs starting at 0, 1/4, 1/2 and 3/4 of the run -> the last two use the 32x64 crops
    cfg = from_dict(T.TrainSegConfig, {
        "model_preset": "tiny", "model": {"test_scale": [96, 64]},
        "augment": {"short_sizes": [64], "max_long": 96}, "batch_size": 1, "epochs": 4, "warmup_iters": 1,
        "augment_final": {"short_sizes": [96], "max_long": 144, "crop": [32, 64]}, "augment_final_from": 0.5})
    assert isinstance(cfg.augment_final, AugmentConfig) and cfg.augment_final.crop == (32, 64)
    res = train(cfg, root, tmp_path / "o", progress=False)
    assert res["iterations"] == 8
    assert shapes == [(64, 96)] * 4 + [(32, 64)] * 4
    assert "epoch 3 (iteration 4) on: augment_final" in capsys.readouterr().out


def test_run_progress_follows_the_schedule_clock():
    from motskit.models.solov2.train import run_progress

    timed = TrainSegConfig(lr_schedule="cosine", schedule_clock="time", max_minutes=10.0, epochs=4)
    assert run_progress(0, 100, timed, 150.0) == pytest.approx(0.25)   # 2.5 of 10 minutes
    iters = TrainSegConfig(epochs=4)
    assert run_progress(300, 100, iters, 1e6) == pytest.approx(0.75)   # no time budget
    capped = TrainSegConfig(epochs=4, max_minutes=10.0)
    assert run_progress(100, 100, capped, 300.0) == pytest.approx(0.5)  # time ends the run first


def test_init_weights_starts_from_a_checkpoint_strictly(toy_kitti, tmp_path):
    from motskit.models.solov2.checkpoint import init_from_checkpoint, save_segmenter
    from motskit.models.solov2.config import preset
    from motskit.models.solov2.model import SOLOv2

    torch.set_num_threads(1)
    root = toy_kitti(seqs={"0000": 2}, splits={"train": ["0000"]})
    torch.manual_seed(7)
    src = SOLOv2(preset("tiny", test_scale=(96, 64)))
    ckpt = save_segmenter(src, tmp_path / "src.pt")
    # lr 0: the run's weights stay those it started from (BatchNorm buffers aside)
    res = train(tiny_cfg(epochs=1, lr=0.0, init_weights=str(ckpt)), root, tmp_path / "ft", progress=False)
    out = res["model"].state_dict()
    for k, v in src.state_dict().items():
        if "running_" not in k and "num_batches" not in k:
            assert torch.equal(out[k], v), k
    fresh = train(tiny_cfg(epochs=1, lr=0.0), root, tmp_path / "fresh", progress=False)["model"].state_dict()
    assert not torch.equal(fresh["head.cate_pred.weight"], src.state_dict()["head.cate_pred.weight"])

    # another class count: refused with the tensor named, unless that head is excluded
    three = SOLOv2(preset("tiny", test_scale=(96, 64), num_classes=3, class_names=("car", "pedestrian", "x")))
    with pytest.raises(ValueError, match=r"src.pt: does not fit .*head.cate_pred.weight \(2, 64, 3, 3\) vs \(3, 64, 3, 3\)"):
        init_from_checkpoint(three, ckpt)
    before = three.state_dict()["head.cate_pred.weight"].clone()
    copied = init_from_checkpoint(three, ckpt, exclude=("head.cate_pred.",))
    assert "head.cate_pred.weight" not in copied and "head.kernel_pred.weight" in copied
    assert torch.equal(three.state_dict()["head.cate_pred.weight"], before)
    assert torch.equal(three.state_dict()["head.kernel_pred.weight"], src.state_dict()["head.kernel_pred.weight"])
    with pytest.raises(FileNotFoundError, match="nope.pt: no such checkpoint"):
        init_from_checkpoint(three, tmp_path / "nope.pt")


def test_model_ema_follows_the_hand_computed_recursion():
    from motskit.models.solov2.train import ModelEMA

    m = torch.nn.BatchNorm1d(1)
    with torch.no_grad():
        m.weight.fill_(1.0)
    ema = ModelEMA(m, decay=0.5)
    expect = 1.0
    for t, w in enumerate([3.0, 5.0, 7.0]):
        with torch.no_grad():
            m.weight.fill_(w)
        m.num_batches_tracked.fill_(t + 1)
        ema.update(m)
        d = min(0.5, (1 + t) / (10 + t))  # 0.1, 2/11, 0.25
        expect = d * expect + (1 - d) * w
        assert float(ema.state["weight"]) == pytest.approx(expect)
        assert int(ema.state["num_batches_tracked"]) == t + 1
    assert expect == pytest.approx(0.25 * (2 / 11 * (0.1 * 1 + 0.9 * 3) + 9 / 11 * 5) + 0.75 * 7)


def test_ema_weights_are_saved_as_the_final_model_and_resume_identically(toy_kitti, tmp_path):
    torch.set_num_threads(1)
    root = toy_kitti(seqs={"0000": 4}, splits={"train": ["0000"]})
    full = train(tiny_cfg(ema_decay=0.9), root, tmp_path / "full", progress=False)
    final = torch.load(full["checkpoint"], weights_only=True)["model"]
    st = torch.load(tmp_path / "full" / "checkpoint_last.pt", weights_only=False)
    assert st["ema"]["updates"] == 4
    k = "head.cate_pred.weight"
    assert torch.equal(final[k], st["ema"]["state"][k]) and not torch.equal(final[k], st["model"][k])
    assert torch.equal(full["model"].state_dict()[k], final[k])
    train(tiny_cfg(ema_decay=0.9, epochs=1), root, tmp_path / "part", progress=False)
    part = train(tiny_cfg(ema_decay=0.9), root, tmp_path / "part", resume=True, progress=False)
    again = torch.load(part["checkpoint"], weights_only=True)["model"]
    for name in final:
        assert torch.equal(final[name], again[name]), name
    with pytest.raises(ValueError, match="ema_decay must be in"):
        tiny_cfg(ema_decay=1.0)
