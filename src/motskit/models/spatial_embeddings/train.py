"""Spatial Embeddings training (`motskit train seg --model spatial-embeddings`).

The data, augmentation, learning-rate schedule, DDP set-up, RNG and checkpoint helpers are
the SOLOv2 trainer's (motskit.models.solov2.train): the same data paths (a KITTI MOTS
layout root incl. `motskit synth` output, or a COCO / KINS .json), the same recipe keys for
the schedule, torchrun with gloo (CPU) or nccl (CUDA), rank 0 writing every file. What
differs is the model (BranchedERFNet, output biases initialised as spec §3), its input
(RGB / 255, edge-padded), the loss (`loss.se_loss`) and the optimiser (Adam, as PointTrack).
Frames are padded to a multiple of 32 by the shared collate; the padding counts as
background for the seed loss. KITTI MOTS ignore regions are not used (the shared dataset
drops them). Files in OUT: checkpoint_last.pt (resume), model_final.pt (what
`load_segmenter` reads), metrics.csv, run.json.
"""

from __future__ import annotations

import csv
import math
import random
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
import torch.distributed as dist
import torch.nn.functional as F
from torch.utils.data import DistributedSampler

import motskit
from motskit.config import from_dict, to_dict
from motskit.models.solov2 import train as seg_train
from motskit.models.solov2.dataset import collate
from motskit.models.solov2.transforms import AugmentConfig, train_transform
from motskit.models.spatial_embeddings.config import SEConfig
from motskit.models.spatial_embeddings.loss import SELossConfig, SETarget, se_loss
from motskit.models.spatial_embeddings.network import BranchedERFNet
from motskit.runinfo import write_run_record


@dataclass
class SETrainConfig:
    """Recipe of `motskit train seg --model spatial-embeddings`. The schedule keys mean what
    they mean for SOLOv2 (motskit.models.solov2.train.TrainSegConfig)."""

    model: dict = field(default_factory=lambda: {"classes": ["car", "pedestrian"], "pad_to": None})
    augment: AugmentConfig = field(default_factory=AugmentConfig)
    loss: SELossConfig = field(default_factory=SELossConfig)
    train_split: str | None = "train"
    frame_stride: int = 1
    coco_image_root: str = "images"
    coco_categories: str = "kins"
    num_workers: int = 0
    cache: bool = False
    epochs: int = 12
    batch_size: int = 2
    lr: float = 5e-4
    weight_decay: float = 0.0
    lr_schedule: str = "cosine"
    schedule_clock: str = "iters"
    min_lr_ratio: float = 0.0
    warmup_iters: int = 100
    warmup_ratio: float = 0.1
    lr_steps: tuple[int, ...] = ()
    lr_gamma: float = 0.1
    grad_clip: float = 10.0
    seed: int = 0
    log_every: int = 20
    max_iters: int | None = None
    max_minutes: float | None = None
    num_threads: int | None = None


def se_model_config(cfg: SETrainConfig) -> SEConfig:
    return from_dict(SEConfig, {**to_dict(SEConfig()), **cfg.model}, "model")


def network_input(images: torch.Tensor, sizes) -> torch.Tensor:
    """uint8 (B, 3, Hp, Wp) RGB, zero-padded -> float RGB in [0, 1], edge-padded (spec §1)."""
    x = images.float() / 255.0
    hp, wp = x.shape[-2:]
    out = torch.empty_like(x)
    for k, (h, w) in enumerate(sizes):
        out[k] = F.pad(x[k:k + 1, :, :h, :w], (0, wp - w, 0, hp - h), mode="replicate")[0]
    return out


def train(cfg: SETrainConfig, data, out, device="cpu", resume: bool = False, progress: bool = True) -> dict:
    """Train; returns {'checkpoint', 'iterations', 'epochs', 'last', 'seconds', 'network'}.
    Under torchrun every rank calls this."""
    from motskit.models.spatial_embeddings.segmenter import save_se_checkpoint

    out = Path(out)
    rank, world, device = seg_train.setup_process(cfg, device)
    mcfg = se_model_config(cfg)
    if cfg.lr_schedule not in ("step", "cosine") or cfg.schedule_clock not in ("iters", "time"):
        raise ValueError(f"lr_schedule must be step / cosine and schedule_clock iters / time, got "
                         f"{cfg.lr_schedule!r}, {cfg.schedule_clock!r}")
    if cfg.schedule_clock == "time" and not cfg.max_minutes:
        raise ValueError("schedule_clock 'time' needs max_minutes (the budget the cosine runs over)")
    dataset = seg_train.build_dataset(data, cfg, cfg.train_split, train_transform(cfg.augment))
    if len(dataset) == 0:
        raise ValueError(f"{data}: the training split has no frames")
    n_cls_data = len(getattr(dataset, "class_ids", mcfg.classes))
    if n_cls_data != len(mcfg.classes):
        raise ValueError(f"the data has {n_cls_data} classes, the model {len(mcfg.classes)} ({mcfg.classes})")
    sampler = (DistributedSampler(dataset, num_replicas=world, rank=rank, shuffle=True, seed=cfg.seed, drop_last=True)
               if world > 1 else None)
    iters_per_epoch = max(1, (len(dataset) // world) // cfg.batch_size)

    net = BranchedERFNet(mcfg.outputs)
    net.init_output(mcfg.n_sigma)
    net.encoder.output_conv.requires_grad_(False)  # unused by the forward pass (ERFNet's pretraining head)
    net = net.to(device)
    params = [p for p in net.parameters() if p.requires_grad]
    opt = torch.optim.Adam(params, lr=cfg.lr, weight_decay=cfg.weight_decay)
    clock = {"progress": None}
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda it: seg_train.lr_factor(it, iters_per_epoch, cfg,
                                                                                  clock["progress"]))
    start_epoch, it = 0, 0
    state_path = out / "checkpoint_last.pt"
    if resume:
        if not state_path.exists():
            raise FileNotFoundError(f"{state_path}: nothing to resume from")
        try:
            st = torch.load(state_path, map_location="cpu", weights_only=True)
        except Exception as e:  # noqa: BLE001
            raise ValueError(f"{state_path}: cannot read the training state ({e.__class__.__name__}: {e})") from None

        def same(d):
            return {k: v for k, v in {**to_dict(SETrainConfig()), **d}.items()
                    if k not in ("epochs", "max_iters", "max_minutes")}
        if same(st["train_config"]) != same(to_dict(cfg)):
            raise ValueError(f"{state_path}: was written with another training config; "
                             "resume with the same --config (only epochs may differ)")
        net.load_state_dict(st["model"])
        opt.load_state_dict(st["optimizer"])
        sched.load_state_dict(st["scheduler"])
        start_epoch, it = int(st["epoch"]), int(st["iteration"])
        rngs = st["rng"]
        r = rngs[rank] if rank < len(rngs) else rngs[0]
        torch.set_rng_state(r["torch"])
        np.random.set_state((r["numpy"][0], np.asarray(r["numpy"][1], dtype=np.uint32), *r["numpy"][2:]))
        random.setstate((r["python"][0], tuple(r["python"][1]), r["python"][2]))
    model = (torch.nn.parallel.DistributedDataParallel(net, device_ids=[device.index] if device.type == "cuda" else None)
             if world > 1 else net)
    fields = ["epoch", "iteration", "lr", "loss", "instance", "variance", "seed", "seconds"]
    metrics = out / "metrics.csv"
    if rank == 0:
        out.mkdir(parents=True, exist_ok=True)
        write_run_record(out, config={"train": to_dict(cfg), "model": to_dict(mcfg)}, seed=cfg.seed,
                         extra={"data": str(data), "device": str(device), "world_size": world, "resume": resume,
                                "frames": len(dataset), "segmenter": "spatial_embeddings"})
        if not (resume and metrics.exists()):
            with open(metrics, "w", newline="") as f:
                csv.writer(f).writerow(fields)
    t0 = time.time()
    last: dict = {}
    done, stop = start_epoch, False
    for epoch in range(start_epoch, cfg.epochs):
        loader = seg_train.epoch_loader(dataset, sampler, cfg, epoch, collate)
        model.train()
        bar = loader
        if progress and rank == 0:
            from tqdm import tqdm
            bar = tqdm(loader, desc=f"epoch {epoch + 1}/{cfg.epochs}", leave=False, dynamic_ncols=True)
        acc = {k: 0.0 for k in ("loss", "instance", "variance", "seed")}
        n_acc = 0
        for batch in bar:
            x = network_input(batch["images"].to(device), batch["sizes"])
            targets = [SETarget(m.to(device), lab.to(device)) for m, lab in zip(batch["masks"], batch["labels"])]
            loss, parts = se_loss(model(x), targets, mcfg.n_sigma, cfg.loss, parts=True)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            if cfg.grad_clip and cfg.grad_clip > 0:
                torch.nn.utils.clip_grad_norm_(params, cfg.grad_clip)
            opt.step()
            if cfg.lr_schedule == "cosine" and cfg.schedule_clock == "time":
                prog = torch.tensor(seg_train.run_progress(it, iters_per_epoch, cfg, time.time() - t0))
                if world > 1:
                    dist.all_reduce(prog, op=dist.ReduceOp.MAX)
                clock["progress"] = float(prog)
            sched.step()
            it += 1
            v = float(loss.detach())
            if not math.isfinite(v):
                raise FloatingPointError(f"loss is {v} at iteration {it} (epoch {epoch + 1})")
            acc["loss"] += v
            for k in ("instance", "variance", "seed"):
                acc[k] += parts[k]
            n_acc += 1
            if n_acc == cfg.log_every or it == cfg.max_iters:
                last = _log(metrics, fields, epoch, it, opt, acc, n_acc, t0, rank)
                acc, n_acc = {k: 0.0 for k in acc}, 0
            if cfg.max_iters is not None and it >= cfg.max_iters:
                stop = True
            if cfg.max_minutes is not None:
                over = torch.tensor(float(time.time() - t0 > 60 * cfg.max_minutes))
                if world > 1:
                    dist.all_reduce(over, op=dist.ReduceOp.MAX)
                stop = stop or bool(over > 0)
            if stop:
                break
        if n_acc:
            last = _log(metrics, fields, epoch, it, opt, acc, n_acc, t0, rank)
        rngs = seg_train._gather_rng(world)
        if rank == 0:
            rngs = [{"torch": r["torch"], "numpy": [r["numpy"][0], torch.from_numpy(np.asarray(r["numpy"][1])),
                                                    *r["numpy"][2:]],
                     "python": [r["python"][0], list(r["python"][1]), r["python"][2]]} for r in rngs]
            seg_train._atomic_save({"model": net.state_dict(), "optimizer": opt.state_dict(),
                                    "scheduler": sched.state_dict(), "epoch": epoch + 1, "iteration": it,
                                    "train_config": to_dict(cfg), "rng": rngs,
                                    "motskit_version": motskit.__version__}, state_path)
            save_se_checkpoint(net, mcfg, out / "model_final.pt")
        done = epoch + 1
        if stop:
            break
    if world > 1:
        dist.barrier()
    return {"checkpoint": out / "model_final.pt", "iterations": it, "epochs": done, "last": last,
            "seconds": time.time() - t0, "network": net}


def _log(path, fields, epoch, it, opt, acc, n, t0, rank) -> dict:
    row = {"epoch": epoch + 1, "iteration": it, "lr": opt.param_groups[0]["lr"],
           **{k: acc[k] / max(n, 1) for k in ("loss", "instance", "variance", "seed")},
           "seconds": round(time.time() - t0, 1)}
    if rank == 0:
        with open(path, "a", newline="") as f:
            csv.writer(f).writerow([row[k] for k in fields])
    return row
