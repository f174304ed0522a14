"""DDP: `torchrun` with two CPU processes (gloo) trains Spatial Embeddings; both ranks end
with the same parameters (gradients were averaged), changed from the start, and rank 0
wrote the checkpoint that holds them."""

import os
import subprocess
import sys

import torch

from tests.models.solov2.conftest import write_toy_kitti

SCRIPT = r'''
import sys, torch
import torch.distributed as dist
from motskit.models.solov2.transforms import AugmentConfig
from motskit.models.spatial_embeddings.train import SETrainConfig, train
root, out = sys.argv[1], sys.argv[2]
cfg = SETrainConfig(augment=AugmentConfig(short_sizes=(48,), max_long=72), batch_size=1, epochs=1, lr=1e-3,
                    warmup_iters=1, log_every=1, seed=4)
res = train(cfg, root, out, progress=False)
rank = dist.get_rank()
torch.save({k: v.detach().clone() for k, v in res["network"].state_dict().items()}, f"{out}/rank{rank}.pt")
dist.barrier()
dist.destroy_process_group()
'''


def test_torchrun_two_cpu_processes(tmp_path):
    root = write_toy_kitti(tmp_path / "toy", {"0000": 4}, (64, 96), 0, {"train": ["0000"]})
    script = tmp_path / "ddp.py"
    script.write_text(SCRIPT)
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node=2",
                           str(script), str(root), str(out)], capture_output=True, text=True, timeout=400,
                          env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert proc.returncode == 0, proc.stderr[-3000:]
    a = torch.load(out / "rank0.pt", weights_only=True)
    b = torch.load(out / "rank1.pt", weights_only=True)
    ck = torch.load(out / "model_final.pt", weights_only=True)
    assert ck["kind"] == "spatial_embeddings"
    from motskit.models.spatial_embeddings.network import BranchedERFNet

    net = BranchedERFNet((4, 2))
    net.init_output(2)
    init = net.state_dict()
    params = {n for n, _ in net.named_parameters()}
    changed = 0
    for k in params:
        assert torch.allclose(a[k], b[k], atol=1e-6), k
        assert torch.equal(a[k], ck["model"][k]), k
        changed += int(a[k].shape == init[k].shape and not torch.equal(a[k], init[k]))
    assert changed > 100
    rows = (out / "metrics.csv").read_text().strip().splitlines()
    assert len(rows) == 3  # header + 2 iterations (4 frames / 2 ranks / batch 1)
