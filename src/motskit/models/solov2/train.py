"""SOLOv2 training loop (`motskit train seg`).

SGD (momentum 0.9, weight decay 1e-4) or AdamW, linear warmup then step decay (x gamma at
each epoch in lr_steps) or cosine decay over the run (counted in iterations, or in wall-clock
time against max_minutes for a fixed CPU budget), gradient clipping (max-norm 35), AMP (float16 + grad scaling) on CUDA
only (optionally bfloat16 autocast on the CPU), a checkpoint every
epoch with everything needed to resume (model, optimizer, scheduler, scaler, epoch, RNG
states), an inference checkpoint (model + config + class list + version), a CSV metrics
log and a run record. Multi-process through torchrun: DistributedDataParallel with nccl on
CUDA and gloo on CPU; rank 0 writes every file.

Learning rate: the spec's COCO recipe is 0.01 for 16 images (linear scaling: 0.01 * B / 16
for B images per step); the seed paper's 0.05 is for an unstated batch. `lr` here is the
value actually used for the global batch (batch_size x world size); recipes say how they
scaled it.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import math
import os
import random
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
import torch.distributed as dist
from torch.utils.data import DataLoader, DistributedSampler, RandomSampler

import motskit
from motskit.fileio import atomic_write
from motskit.config import from_dict, to_dict
from motskit.models.solov2.config import SOLOv2Config, preset
from motskit.models.solov2.dataset import COCOSegDataset, KittiMOTSSegDataset, collate
from motskit.models.solov2.loss import LossConfig, SOLOv2Loss
from motskit.models.solov2.targets import build_targets
from motskit.models.solov2.transforms import AugmentConfig, train_transform
from motskit.runinfo import write_run_record


@dataclass
class TrainSegConfig:
    """Everything `motskit train seg` needs besides --data / --out."""

    model_preset: str = "r34_light"
    model: dict = field(default_factory=dict)       # SOLOv2Config overrides on the preset
    augment: AugmentConfig = field(default_factory=AugmentConfig)
    # optional second augmentation (e.g. crops at the test scale) for the epochs that start
    # after `augment_final_from` of the run (fraction of max_minutes with schedule_clock
    # 'time', else of the planned iterations)
    augment_final: AugmentConfig | None = None
    augment_final_from: float = 0.5
    loss: LossConfig = field(default_factory=LossConfig)
    # data
    train_split: str | None = "train"   # seqmap name in the data root; None = all sequences
    frame_stride: int = 1
    coco_image_root: str = "images"      # COCO json: image folder, relative to the json's folder
    coco_categories: str = "kins"        # 'kins' or 'coco' category map
    num_workers: int = 0
    cache: bool = False                  # KITTI MOTS layout, num_workers 0: keep decoded frames and masks in memory
    # optimisation
    epochs: int = 12
    batch_size: int = 2                  # per process
    lr: float = 0.00125                  # 0.01 x 2 / 16 (spec COCO recipe, linear scaling)
    optimizer: str = "sgd"               # 'sgd' (momentum) or 'adamw' (betas below)
    momentum: float = 0.9
    betas: tuple[float, float] = (0.9, 0.999)
    weight_decay: float = 1e-4
    lr_schedule: str = "step"            # 'step' (lr_steps, lr_gamma) or 'cosine' (to lr * min_lr_ratio)
    schedule_clock: str = "iters"        # cosine progress: 'iters' (of epochs / max_iters) or 'time' (of max_minutes)
    min_lr_ratio: float = 0.0
    warmup_iters: int = 500
    warmup_ratio: float = 0.01
    lr_steps: tuple[int, ...] = (8, 11)  # epochs after which lr *= lr_gamma
    lr_gamma: float = 0.1
    grad_clip: float = 35.0
    amp: bool = True                     # float16 autocast + grad scaling, on CUDA only
    cpu_bf16: bool = False               # bfloat16 autocast on the CPU (fast with AMX / AVX512-BF16)
    seed: int = 0
    ema_decay: float = 0.0               # >0: keep an exponential moving average of the weights; it is what model_final.pt holds
    init_weights: str | None = None      # motskit SOLOv2 checkpoint to start from (fine-tuning; ignored on resume)
    init_exclude: tuple[str, ...] = ()   # tensor-name prefixes left at their initialisation (e.g. another class count)
    log_every: int = 20
    max_iters: int | None = None         # stop early (smoke tests)
    max_minutes: float | None = None     # wall-clock budget: stop (and save) after the step that passes it
    num_threads: int | None = None       # torch CPU threads (None: leave as is)

    def __post_init__(self):
        if isinstance(self.augment_final, dict):
            self.augment_final = from_dict(AugmentConfig, self.augment_final, "augment_final")
        if not 0.0 <= self.ema_decay < 1.0:
            raise ValueError(f"ema_decay must be in [0, 1), got {self.ema_decay}")
        if self.cache and self.num_workers:
            raise ValueError("cache: true needs num_workers: 0 (the loader's workers start afresh each epoch, "
                             "so a cache in them would be thrown away)")


def model_config(cfg: TrainSegConfig) -> SOLOv2Config:
    base = to_dict(preset(cfg.model_preset))
    base.update(cfg.model)
    return from_dict(SOLOv2Config, base, "model")


def check_schedule(cfg: TrainSegConfig) -> None:
    if cfg.optimizer not in ("sgd", "adamw"):
        raise ValueError(f"optimizer must be 'sgd' or 'adamw', got {cfg.optimizer!r}")
    if cfg.lr_schedule not in ("step", "cosine"):
        raise ValueError(f"lr_schedule must be 'step' or 'cosine', got {cfg.lr_schedule!r}")
    if cfg.schedule_clock not in ("iters", "time"):
        raise ValueError(f"schedule_clock must be 'iters' or 'time', got {cfg.schedule_clock!r}")
    if cfg.lr_schedule == "cosine" and cfg.schedule_clock == "time" and not cfg.max_minutes:
        raise ValueError("schedule_clock 'time' needs max_minutes (the budget the cosine runs over)")


def total_iters(iters_per_epoch: int, cfg: TrainSegConfig) -> int:
    """Iterations the run is planned for: epochs x iters_per_epoch, capped by max_iters."""
    n = cfg.epochs * iters_per_epoch
    return max(1, min(n, cfg.max_iters) if cfg.max_iters is not None else n)


def lr_factor(it: int, iters_per_epoch: int, cfg: TrainSegConfig, progress: float | None = None) -> float:
    """Multiplier of cfg.lr at iteration `it` (0-based): linear warmup from warmup_ratio,
    times (step) lr_gamma for every step epoch already passed, or (cosine)
    min_lr_ratio + (1 - min_lr_ratio) * (1 + cos(pi * progress)) / 2. progress in [0, 1] is
    the fraction of the run done; None = it / total_iters."""
    if cfg.lr_schedule == "cosine":
        if progress is None:
            progress = it / total_iters(iters_per_epoch, cfg)
        p = min(max(float(progress), 0.0), 1.0)
        f = cfg.min_lr_ratio + (1 - cfg.min_lr_ratio) * 0.5 * (1 + math.cos(math.pi * p))
    else:
        f = cfg.lr_gamma ** sum(it >= s * iters_per_epoch for s in cfg.lr_steps)
    if it < cfg.warmup_iters:
        f *= cfg.warmup_ratio + (1 - cfg.warmup_ratio) * it / cfg.warmup_iters
    return f


def run_progress(it: int, iters_per_epoch: int, cfg: TrainSegConfig, elapsed_s: float) -> float:
    """Fraction of the run done: of max_minutes with a time-clocked cosine, else of the
    planned iterations (and of max_minutes when that ends the run first)."""
    if cfg.lr_schedule == "cosine" and cfg.schedule_clock == "time":
        return elapsed_s / (60 * cfg.max_minutes)
    p = it / total_iters(iters_per_epoch, cfg)
    return max(p, elapsed_s / (60 * cfg.max_minutes)) if cfg.max_minutes else p


def normalise(images: torch.Tensor, sizes, mcfg: SOLOv2Config) -> torch.Tensor:
    """uint8 (B, 3, H, W) RGB, padded -> float network input; padding is 0 after
    normalisation (as in mmdet, which pads the normalised image)."""
    x = images.float()
    if mcfg.input_format == "BGR":
        x = x.flip(1)
    mean = torch.tensor(mcfg.pixel_mean, device=x.device).view(1, 3, 1, 1)
    std = torch.tensor(mcfg.pixel_std, device=x.device).view(1, 3, 1, 1)
    x = (x - mean) / std
    valid = torch.zeros((x.shape[0], 1, *x.shape[2:]), device=x.device)
    for k, (h, w) in enumerate(sizes):
        valid[k, :, :h, :w] = 1
    return x * valid


def build_dataset(data, cfg: TrainSegConfig, split: str | None, transform):
    data = Path(data)
    if data.suffix == ".json":
        return COCOSegDataset(data, data.parent / cfg.coco_image_root, cfg.coco_categories,
                              transform=transform)
    if not data.is_dir():
        raise FileNotFoundError(f"{data}: no such dataset root (a KITTI MOTS layout folder or a COCO .json)")
    return KittiMOTSSegDataset(data, split=split, transform=transform, frame_stride=cfg.frame_stride,
                               cache=cfg.cache)


class CollateWithTargets:
    """Batch collation that also builds the targets (so DataLoader workers do it)."""

    def __init__(self, mcfg: SOLOv2Config):
        self.grids, self.ranges = tuple(mcfg.grids), tuple(mcfg.scale_ranges)
        self.num_classes, self.sigma, self.stride = mcfg.num_classes, mcfg.sigma, mcfg.mask_stride

    def __call__(self, samples):
        b = collate(samples)
        b["targets"] = [build_targets(m, lab, self.grids, self.ranges, self.num_classes, self.sigma, self.stride)
                        for m, lab in zip(b["masks"], b["labels"])]
        return b


class ModelEMA:
    """Exponential moving average of a module's state (weights and BatchNorm statistics):
    ema = d * ema + (1 - d) * current after every step, with d = min(decay, (1 + t) / (10 + t))
    at update t (0-based) so that the first updates follow the fast-moving early weights.
    Integer buffers (BatchNorm's counters) are copied."""

    def __init__(self, model: torch.nn.Module, decay: float):
        self.decay, self.updates = float(decay), 0
        self.state = {k: v.detach().clone() for k, v in model.state_dict().items()}

    @torch.no_grad()
    def update(self, model: torch.nn.Module) -> None:
        d = min(self.decay, (1 + self.updates) / (10 + self.updates))
        for k, v in model.state_dict().items():
            if v.dtype.is_floating_point:
                self.state[k].mul_(d).add_(v.detach(), alpha=1 - d)
            else:
                self.state[k].copy_(v)
        self.updates += 1

    def state_dict(self) -> dict:
        return {"decay": self.decay, "updates": self.updates, "state": self.state}

    def load_state_dict(self, st: dict) -> None:
        self.decay, self.updates = float(st["decay"]), int(st["updates"])
        self.state = {k: v.clone() for k, v in st["state"].items()}


def _dist_info():
    if "RANK" in os.environ and "WORLD_SIZE" in os.environ and int(os.environ["WORLD_SIZE"]) > 1:
        return int(os.environ["RANK"]), int(os.environ["WORLD_SIZE"]), int(os.environ.get("LOCAL_RANK", 0))
    return 0, 1, 0


def setup_process(cfg, device) -> tuple[int, int, torch.device]:
    """This process's (rank, world size, device) under torchrun or alone: joins the process
    group (nccl on CUDA, gloo on CPU), sets the thread count and seeds every RNG with
    cfg.seed + rank. Shared by every segmenter's training loop."""
    rank, world, local_rank = _dist_info()
    device = torch.device(device)
    if device.type == "cuda" and world > 1:
        device = torch.device("cuda", local_rank)
        torch.cuda.set_device(device)
    if world > 1 and not dist.is_initialized():
        dist.init_process_group("nccl" if device.type == "cuda" else "gloo")
    if cfg.num_threads:
        torch.set_num_threads(cfg.num_threads)
    seed = cfg.seed + rank
    random.seed(seed); np.random.seed(seed); torch.manual_seed(seed)
    return rank, world, device


def epoch_loader(dataset, sampler, cfg, epoch: int, collate) -> DataLoader:
    """This epoch's DataLoader: the DistributedSampler (moved to `epoch`) under DDP, else a
    RandomSampler seeded by (cfg.seed, epoch), so a resumed run sees the same order."""
    if sampler is not None:
        sampler.set_epoch(epoch)
        s = sampler
    else:
        s = RandomSampler(dataset, generator=torch.Generator().manual_seed(cfg.seed * 1000 + epoch))
    return DataLoader(dataset, batch_size=cfg.batch_size, sampler=s, collate_fn=collate,
                      num_workers=cfg.num_workers, drop_last=True,
                      generator=torch.Generator().manual_seed(cfg.seed * 1000 + epoch + 1))


def _atomic_save(obj, path: Path) -> None:
    with atomic_write(path) as tmp:
        torch.save(obj, tmp)


def inference_checkpoint(model: torch.nn.Module, mcfg: SOLOv2Config, state: dict | None = None) -> dict:
    """The checkpoint layout `load_segmenter` reads (weights: `state`, else the model's)."""
    state = model.state_dict() if state is None else state
    return {"model": {k: v.detach().cpu() for k, v in state.items()},
            "config": to_dict(mcfg), "classes": list(mcfg.class_names),
            "motskit_version": motskit.__version__}


def _rng_state() -> dict:
    return {"torch": torch.get_rng_state(), "numpy": np.random.get_state(), "python": random.getstate(),
            "cuda": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else None}


def _set_rng_state(st: dict) -> None:
    torch.set_rng_state(st["torch"])
    np.random.set_state(st["numpy"])
    random.setstate(st["python"])
    if st.get("cuda") is not None and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(st["cuda"])


def train(cfg: TrainSegConfig, data, out, device: str | torch.device = "cpu", resume: bool = False,
          progress: bool = True) -> dict:
    """Train; returns {'checkpoint': path of the inference checkpoint, 'iterations', 'epochs',
    'last': last logged losses, 'seconds', 'model': the trained module, with the averaged
    weights when ema_decay > 0}. Under torchrun every rank calls this."""
    from motskit.models.solov2.model import SOLOv2  # the model engineer's module

    out = Path(out)
    rank, world, device = setup_process(cfg, device)

    mcfg = model_config(cfg)
    dataset = build_dataset(data, cfg, cfg.train_split, train_transform(cfg.augment))
    if len(dataset) == 0:
        raise ValueError(f"{data}: the training split has no frames")
    if world > 1:
        sampler = DistributedSampler(dataset, num_replicas=world, rank=rank, shuffle=True, seed=cfg.seed,
                                     drop_last=True)
    else:
        sampler = None
    iters_per_epoch = (len(dataset) // world) // cfg.batch_size if world > 1 else len(dataset) // cfg.batch_size
    iters_per_epoch = max(1, iters_per_epoch)

    check_schedule(cfg)
    model = SOLOv2(mcfg)
    if cfg.init_weights and not resume:
        from motskit.models.solov2.checkpoint import init_from_checkpoint
        init_from_checkpoint(model, cfg.init_weights, tuple(cfg.init_exclude))
    model = model.to(device)
    params = [p for p in model.parameters() if p.requires_grad]
    if cfg.optimizer == "adamw":
        opt = torch.optim.AdamW(params, lr=cfg.lr, betas=tuple(cfg.betas), weight_decay=cfg.weight_decay)
    else:
        opt = torch.optim.SGD(params, lr=cfg.lr, momentum=cfg.momentum, weight_decay=cfg.weight_decay)
    clock = {"progress": None, "elapsed": 0.0}  # time-clocked cosine: fraction of max_minutes used
    sched = torch.optim.lr_scheduler.LambdaLR(
        opt, lambda it: lr_factor(it, iters_per_epoch, cfg, clock["progress"]))
    use_amp = bool(cfg.amp and device.type == "cuda")
    scaler = torch.amp.GradScaler("cuda", enabled=use_amp)
    criterion = SOLOv2Loss(cfg.loss)
    ema = ModelEMA(model, cfg.ema_decay) if cfg.ema_decay > 0 else None

    start_epoch, it = 0, 0
    state_path = out / "checkpoint_last.pt"
    if resume:
        if not state_path.exists():
            raise FileNotFoundError(f"{state_path}: nothing to resume from")
        from motskit.fileio import torch_load

        st = torch_load(state_path, "training state", allow_numpy=True)  # tensors + plain data only
        defaults = to_dict(TrainSegConfig())  # keys added since the state was written: their defaults

        def same(d):  # the length of the run may change on resume, nothing else
            return {k: v for k, v in {**defaults, **d}.items() if k not in ("epochs", "max_iters", "max_minutes")}
        if same(st["train_config"]) != same(to_dict(cfg)):
            raise ValueError(f"{state_path}: was written with another training config; "
                             "resume with the same --config (only epochs may differ)")
        model.load_state_dict(st["model"])
        opt.load_state_dict(st["optimizer"])
        sched.load_state_dict(st["scheduler"])
        scaler.load_state_dict(st["scaler"])
        if ema is not None:
            ema.load_state_dict(st["ema"])
        start_epoch, it = st["epoch"], st["iteration"]
        clock["elapsed"] = float(st.get("elapsed", 0.0))
        _set_rng_state(st["rng"][rank] if rank < len(st["rng"]) else st["rng"][0])
    ddp_model = torch.nn.parallel.DistributedDataParallel(
        model, device_ids=[device.index] if device.type == "cuda" else None) if world > 1 else model

    if rank == 0:
        out.mkdir(parents=True, exist_ok=True)
        write_run_record(out, config={"train": to_dict(cfg), "model": to_dict(mcfg)}, seed=cfg.seed,
                         extra={"data": str(data), "device": str(device), "world_size": world,
                                "resume": resume, "frames": len(dataset)})
    metrics_path = out / "metrics.csv"
    fields = ["epoch", "iteration", "lr", "loss", "loss_cate", "loss_mask", "num_pos", "seconds"]
    if rank == 0 and not (resume and metrics_path.exists()):
        with open(metrics_path, "w", newline="") as f:
            csv.writer(f).writerow(fields)

    t0 = time.time()
    t_sched = t0 - clock["elapsed"]  # the time-clocked schedule goes on with the time already used
    last: dict = {}
    stop = False
    done = start_epoch
    final_tf = train_transform(cfg.augment_final) if cfg.augment_final is not None else None
    for epoch in range(start_epoch, cfg.epochs):
        switch = False
        if final_tf is not None and dataset.transform is not final_tf:
            prog = torch.tensor(run_progress(it, iters_per_epoch, cfg, time.time() - t_sched))
            if world > 1:  # every rank switches at the same epoch (the clocks differ a little)
                dist.all_reduce(prog, op=dist.ReduceOp.MAX)
            switch = float(prog) >= cfg.augment_final_from
        if switch:
            dataset.transform = final_tf
            if rank == 0:
                print(f"epoch {epoch + 1} (iteration {it}) on: augment_final", flush=True)
        loader = epoch_loader(dataset, sampler, cfg, epoch, CollateWithTargets(mcfg))
        ddp_model.train()
        bar = loader
        if progress and rank == 0:
            from tqdm import tqdm
            bar = tqdm(loader, desc=f"epoch {epoch + 1}/{cfg.epochs}", leave=False, dynamic_ncols=True)
        acc = {"loss": 0.0, "loss_cate": 0.0, "loss_mask": 0.0, "num_pos": 0, "n": 0}
        for batch in bar:
            x = normalise(batch["images"].to(device), batch["sizes"], mcfg)
            targets = [[lt.to(device) for lt in per_img] for per_img in batch["targets"]]
            if use_amp:
                ctx = torch.autocast("cuda", dtype=torch.float16)
            elif device.type == "cpu" and cfg.cpu_bf16:
                ctx = torch.autocast("cpu", dtype=torch.bfloat16)
            else:
                ctx = contextlib.nullcontext()
            with ctx:
                o = ddp_model(x)
            losses = criterion(o.cate_preds, o.kernel_preds, o.mask_feats, targets)
            opt.zero_grad(set_to_none=True)
            scaler.scale(losses["loss"]).backward()
            scaler.unscale_(opt)
            if cfg.grad_clip and cfg.grad_clip > 0:
                torch.nn.utils.clip_grad_norm_(params, cfg.grad_clip)
            scaler.step(opt)
            scaler.update()
            if ema is not None:
                ema.update(model)
            if cfg.lr_schedule == "cosine" and cfg.schedule_clock == "time":
                prog = torch.tensor(run_progress(it, iters_per_epoch, cfg, time.time() - t_sched))
                if world > 1:  # every rank uses the same lr
                    dist.all_reduce(prog, op=dist.ReduceOp.MAX)
                clock["progress"] = float(prog)
            sched.step()
            it += 1
            vals = {k: float(losses[k].detach()) for k in ("loss", "loss_cate", "loss_mask")}
            if not math.isfinite(vals["loss"]):
                raise FloatingPointError(f"loss is {vals['loss']} at iteration {it} (epoch {epoch + 1})")
            for k, v in vals.items():
                acc[k] += v
            acc["num_pos"] += int(losses["num_pos"])
            acc["n"] += 1
            if acc["n"] == cfg.log_every or it == cfg.max_iters:
                last = _log(metrics_path, fields, epoch, it, opt, acc, t0, rank, bar)
                acc = {k: 0 for k in acc}
            if cfg.max_iters is not None and it >= cfg.max_iters:
                stop = True
            if cfg.max_minutes is not None:
                over = torch.tensor(float(time.time() - t0 > 60 * cfg.max_minutes))
                if world > 1:  # every rank stops at the same step
                    dist.all_reduce(over, op=dist.ReduceOp.MAX)
                stop = stop or bool(over > 0)
            if stop:
                break
        if stop and rank == 0:
            print(f"stopping at iteration {it} (epoch {epoch + 1}): "
                  f"{'max_iters' if cfg.max_iters is not None and it >= cfg.max_iters else 'max_minutes'} reached",
                  flush=True)
        if acc["n"]:
            last = _log(metrics_path, fields, epoch, it, opt, acc, t0, rank, bar)
        if rank == 0:
            _atomic_save({"model": model.state_dict(), "optimizer": opt.state_dict(),
                          "scheduler": sched.state_dict(), "scaler": scaler.state_dict(),
                          "epoch": epoch + 1, "iteration": it, "train_config": to_dict(cfg),
                          "elapsed": time.time() - t_sched, "ema": ema.state_dict() if ema is not None else None,
                          "rng": _gather_rng(world), "motskit_version": motskit.__version__}, state_path)
            _atomic_save(inference_checkpoint(model, mcfg, ema.state if ema is not None else None),
                         out / "model_final.pt")
        elif world > 1:
            _gather_rng(world)
        done = epoch + 1
        if stop:
            break
    if world > 1:
        dist.barrier()
    if ema is not None:  # the module returned holds what model_final.pt holds
        model.load_state_dict(ema.state)
    return {"checkpoint": out / "model_final.pt", "iterations": it, "epochs": done,
            "last": last, "seconds": time.time() - t0, "model": model}


def _gather_rng(world: int) -> list:
    """RNG states of every rank (rank 0 stores them all so each can resume its own)."""
    st = _rng_state()
    if world == 1:
        return [st]
    gathered = [None] * world
    dist.all_gather_object(gathered, st)
    return gathered


def _log(path, fields, epoch, it, opt, acc, t0, rank, bar) -> dict:
    n = max(acc["n"], 1)
    row = {"epoch": epoch + 1, "iteration": it, "lr": opt.param_groups[0]["lr"],
           "loss": acc["loss"] / n, "loss_cate": acc["loss_cate"] / n, "loss_mask": acc["loss_mask"] / n,
           "num_pos": acc["num_pos"] / n, "seconds": round(time.time() - t0, 1)}
    if rank == 0:
        with open(path, "a", newline="") as f:
            csv.writer(f).writerow([row[k] for k in fields])
        if hasattr(bar, "set_postfix"):
            bar.set_postfix(loss=f"{row['loss']:.3f}", cate=f"{row['loss_cate']:.3f}",
                            mask=f"{row['loss_mask']:.3f}", lr=f"{row['lr']:.2g}")
    return row


__all__ = ["TrainSegConfig", "train", "model_config", "lr_factor", "run_progress", "total_iters", "check_schedule", "normalise", "inference_checkpoint",
           "build_dataset", "dataclasses"]
