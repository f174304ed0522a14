"""DDP smoke test: `torchrun` with two CPU processes (gloo) trains the tiny model; every
rank ends with the same weights (gradients were averaged), different from the start, both
switch to the final augmentation at the same epoch, and rank 0 wrote the checkpoint."""

import subprocess
import sys

import torch

SCRIPT = r'''
import sys, torch
# (thread count is set per test in test bodies; conftest resets it between tests)
from motskit.models.solov2.train import TrainSegConfig, train
from motskit.models.solov2.transforms import AugmentConfig
import torch.distributed as dist
root, out = sys.argv[1], sys.argv[2]
cfg = TrainSegConfig(model_preset="tiny", augment=AugmentConfig(short_sizes=(64,), max_long=96),
                     augment_final=AugmentConfig(short_sizes=(64,), max_long=96, crop=(32, 48)),
                     augment_final_from=0.5, batch_size=1, epochs=2, lr=0.02, warmup_iters=1, log_every=1, seed=5)
res = train(cfg, root, out, progress=False)
rank = dist.get_rank()
torch.save({k: v.detach().clone() for k, v in res["model"].state_dict().items()}, f"{out}/rank{rank}.pt")
dist.barrier()
dist.destroy_process_group()
'''


def test_torchrun_two_cpu_processes(toy_kitti, tmp_path):
    root = toy_kitti(seqs={"0000": 4}, splits={"train": ["0000"]})
    script = tmp_path / "ddp.py"
    script.write_text(SCRIPT)
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node=2", str(script),
         str(root), str(out)],
        capture_output=True, text=True, timeout=240,
        env={**__import__("os").environ, "OMP_NUM_THREADS": "1"},
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    a = torch.load(out / "rank0.pt", weights_only=True)
    b = torch.load(out / "rank1.pt", weights_only=True)
    ck = torch.load(out / "model_final.pt", weights_only=True)
    torch.manual_seed(0)
    from motskit.models.solov2.config import preset
    from motskit.models.solov2.model import SOLOv2
    net = SOLOv2(preset("tiny"))
    init = net.state_dict()
    params = {n for n, _ in net.named_parameters()}  # BN running stats stay per rank
    changed = 0
    for k, v in a.items():
        if k in params:
            assert torch.allclose(v, b[k], atol=1e-6), k
            changed += int(not torch.equal(v, init[k]))
        assert torch.equal(v, ck["model"][k]), k
    assert changed > 10
    # 4 frames / 2 ranks / batch 1 = 2 iterations per epoch; the second epoch on crops
    # (the switch is agreed on with an all-reduce that every rank must join, or the run hangs)
    rows = (out / "metrics.csv").read_text().strip().splitlines()
    assert len(rows) == 5
    assert "epoch 2 (iteration 2) on: augment_final" in proc.stdout
