"""Training of the embedder (spec §3): batch-hard triplets of GT crops, Adam, step schedule,
per-epoch validation by tracking the val sequences, checkpoints, resume, DDP.

Outputs in `out`: last.pt (every epoch, with optimiser/scheduler state for --resume),
best.pt (best validation by `val_metric`), metrics.csv (one row per epoch), run.json.
Each rank draws its own batches from a numpy generator seeded by (seed, rank, epoch, step),
so a resumed run continues with the batches it would have drawn. Under torchrun, gradients
are averaged by DistributedDataParallel (gloo on CPU, nccl on CUDA); rank 0 validates and
writes. Embeddings of the validation use the trained point counts and a generator seeded
per sequence; each validation also records the embedding distance scale (`distance_stats`:
same-id / other-id distance quantiles across consecutive frames), stored in the checkpoints
as `distance_stats` so tracker thresholds can be checked against it. `max_minutes` caps the
whole run's wall clock (see `train`).
"""

from __future__ import annotations

import csv
import math
import os
import time
from pathlib import Path

import numpy as np
import torch
import torch.distributed as dist

from motskit import config as cfgmod
from motskit.data.classes import CLASS_NAMES, class_id
from motskit.data.kitti_mots import KittiMOTSLayout, read_seqmap
from motskit.models.pointtrack.config import TrainConfig
from motskit.models.pointtrack.dataset import TrackData, crop_point_clouds
from motskit.models.pointtrack.embedder import Embedder, build_model, read_checkpoint, save_checkpoint
from motskit.models.pointtrack.loss import batch_hard_triplet, sample_triplet_batch
from motskit.runinfo import write_run_record

CSV_FIELDS = ["epoch", "steps", "loss", "active", "d_pos", "d_neg", "lr", "val_IDS", "val_AssA", "val_IDS_geometry",
              "seconds", "best"]


def split_sequences(root, cfg: TrainConfig) -> tuple[list[str], list[str]]:
    """Train / val sequences: from the config, else train.seqmap / val.seqmap of the root,
    else all sequences for training and none for validation."""
    layout = KittiMOTSLayout(root)
    allseq = layout.sequences()
    train, val = list(cfg.train_sequences), list(cfg.val_sequences)
    root = Path(root)
    if not train and (root / "train.seqmap").exists():
        train = sorted(read_seqmap(root / "train.seqmap"))
    if not val and not cfg.val_sequences and (root / "val.seqmap").exists():
        val = sorted(read_seqmap(root / "val.seqmap"))
    if not train:
        train = [s for s in allseq if s not in val]
    for s in train + val:
        if s not in allseq:
            raise ValueError(f"{root}: sequence {s} not found (have {', '.join(allseq)})")
    return train, val


class OutOfTime(Exception):
    """Validation stopped at the run's deadline."""


QUANTILES = (0.05, 0.25, 0.5, 0.75, 0.95)


def distance_stats(records, quantiles=QUANTILES) -> dict:
    """Embedding distance scale from (seq, frame, id, class, embedding) records: quantiles of
    the Euclidean distance between detections of consecutive frames of the same sequence and
    class, for the same GT id and for different ids (what the tracker's embedding thresholds
    compare against)."""
    by = {}
    for s, t, i, c, e in records:
        by.setdefault((s, t, c), []).append((i, e))
    same, diff = [], []
    for (s, t, c), cur in by.items():
        nxt = by.get((s, t + 1, c))
        if not nxt:
            continue
        a = np.stack([e for _, e in cur]).astype(np.float64)
        b = np.stack([e for _, e in nxt]).astype(np.float64)
        d = np.sqrt(((a[:, None] - b[None]) ** 2).sum(-1))
        eq = np.array([i for i, _ in cur])[:, None] == np.array([i for i, _ in nxt])[None]
        same.append(d[eq])
        diff.append(d[~eq])
    out = {"quantiles": list(quantiles)}
    for name, v in (("same_id", same), ("other_id", diff)):
        v = np.concatenate(v) if v else np.zeros(0)
        out[name] = {"pairs": int(len(v)), "q": [round(float(x), 4) for x in np.quantile(v, quantiles)] if len(v) else []}
    return out


def _dist_setup(device: str) -> tuple[int, int, torch.device]:
    world = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    dev = torch.device(device)
    if world > 1 and not dist.is_initialized():
        backend = "nccl" if dev.type == "cuda" else "gloo"
        if dev.type == "cuda":
            dev = torch.device("cuda", int(os.environ.get("LOCAL_RANK", "0")))
            torch.cuda.set_device(dev)
        dist.init_process_group(backend)
    return rank, world, dev


def train(root, out, cfg: TrainConfig, resume: bool = False, progress: bool = True, log=print,
          validate=None) -> dict:
    """Train; returns {'best': value, 'epochs': n, 'out': path}.

    validate: the per-epoch validation, a callable (layout, sequences, embedder or None,
    tracker, max_frames, class_names, deadline=, cache=) -> {'IDS', 'AssA', ...} that
    raises OutOfTime past the deadline; motskit.app.validation.track_and_evaluate tracks the
    val sequences with motskit's tracker (what `motskit train embed` passes). Needed when
    the config has validation sequences (this module does not depend on the tracker).

    cfg.max_minutes caps the wall clock of this call from its start (data loading and every
    validation included): the step loop stops when the time left no longer covers the
    epoch-end validation (its last duration x1.5; before the first one, 3x the geometry-only
    validation, which runs before training), and a validation still running at the deadline
    is abandoned (its row has no val_IDS; best.pt keeps the last validated best)."""
    t_start = time.perf_counter()
    deadline = t_start + cfg.max_minutes * 60 if cfg.max_minutes else None
    out = Path(out)
    rank, world, dev = _dist_setup(cfg.device)
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    ecfg = cfg.embedder
    class_ids = [class_id(c) for c in ecfg.classes]
    train_seqs, val_seqs = split_sequences(root, cfg)
    if val_seqs and validate is None:
        raise ValueError(f"{root}: validation sequences {val_seqs} but no validate function; pass "
                         "validate=motskit.app.validation.track_and_evaluate (or configure no val sequences)")
    data = TrackData(root, train_seqs, class_ids, cfg.min_area, cfg.min_track_len, ecfg.points.grow, cfg.frame_cache)
    ntracks = data.num_tracks()
    if not any(ntracks.values()):
        raise ValueError(f"{root}: no tracks of {list(ecfg.classes)} with >= {cfg.min_track_len} appearances "
                         f"in {', '.join(train_seqs)}")
    n_pre = data.preload(progress and rank == 0)
    torch.manual_seed(cfg.seed)
    model = build_model(ecfg).to(dev)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    sched = torch.optim.lr_scheduler.MultiStepLR(opt, milestones=list(cfg.milestones), gamma=cfg.gamma)
    start_epoch, best, history = 0, None, []
    last_path, best_path = out / "last.pt", out / "best.pt"
    if resume:
        if not last_path.exists():
            raise FileNotFoundError(f"{last_path}: nothing to resume")
        ck = read_checkpoint(last_path)
        model.load_state_dict(ck["state_dict"])
        opt.load_state_dict(ck["optimizer"])
        sched.load_state_dict(ck["scheduler"])
        start_epoch, best = int(ck["epoch"]) + 1, ck.get("best")
        if rank == 0:
            log(f"resumed from {last_path} at epoch {start_epoch}")
    net = model
    if world > 1:
        net = torch.nn.parallel.DistributedDataParallel(model, find_unused_parameters=True)
    if rank == 0:
        out.mkdir(parents=True, exist_ok=True)
        write_run_record(out, config=cfgmod.to_dict(cfg), seed=cfg.seed,
                         extra={"root": str(root), "train_sequences": train_seqs, "val_sequences": val_seqs,
                                "tracks": {CLASS_NAMES[c]: n for c, n in ntracks.items()}, "world_size": world,
                                "resume": resume})
        log(f"{n_pre} frames of crops loaded; train sequences {train_seqs} ({', '.join(f'{CLASS_NAMES[c]} {n} tracks' for c, n in ntracks.items())}); "
            f"val {val_seqs}")
    lower = cfg.val_metric.upper() == "IDS"
    gen = torch.Generator(device=dev)
    layout = KittiMOTSLayout(root)
    geometry, reserve = None, 0.0
    # validation GT and images are read once (images only for short validations: <= 1000 frames)
    val_cache = {"keep_images": bool(cfg.val_max_frames) and cfg.val_max_frames * len(val_seqs) <= 1000}
    if rank == 0 and val_seqs:  # geometry-only reference (once); its time sizes the first reserve
        t0 = time.perf_counter()
        geometry = validate(layout, val_seqs, None, cfg.tracker, cfg.val_max_frames, ecfg.classes,
                                      cache=val_cache)
        reserve = 3.0 * (time.perf_counter() - t0)
        log(f"geometry-only validation: IDS {geometry['IDS']} ({time.perf_counter() - t0:.1f} s)")
    epoch = start_epoch
    for epoch in range(start_epoch, cfg.epochs):
        net.train()
        sums = {"loss": 0.0, "active": 0.0, "d_pos": 0.0, "d_neg": 0.0}
        steps = 0
        bar = range(cfg.steps_per_epoch)
        if progress and rank == 0:
            from tqdm import tqdm

            bar = tqdm(bar, desc=f"epoch {epoch + 1}/{cfg.epochs}", unit="step", leave=False)
        stop = False
        for step in bar:
            rng = np.random.default_rng([cfg.seed, rank, epoch, step])
            gen.manual_seed(int(rng.integers(2**62)))
            crops, labels, groups = [], [], []
            for c in class_ids:
                tr = data.tracks[c]
                if not tr:
                    continue
                for ti, ai in sample_triplet_batch([len(t) for t in tr], cfg.tracks_per_batch, cfg.max_gap, rng):
                    s, t, oid = tr[ti][ai]
                    crops.append(data.crop(s, t, oid))
                    labels.append(c * 1_000_000 + ti)
                    groups.append(c)
            pc = crop_point_clouds(crops, ecfg.points, gen, train=True, device=dev)
            cls_t = torch.tensor(groups, device=dev)
            emb = net(pc.fg, pc.env, pc.box, cls_t)
            loss, st = batch_hard_triplet(emb, torch.tensor(labels, device=dev), cfg.margin, groups=cls_t)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            steps += 1
            sums["loss"] += float(loss.detach())
            for k in ("active", "d_pos", "d_neg"):
                sums[k] += st[k]
            if progress and rank == 0 and hasattr(bar, "set_postfix"):
                bar.set_postfix(loss=f"{sums['loss'] / steps:.4f}", active=f"{sums['active'] / steps:.2f}")
            if deadline is not None and time.perf_counter() + reserve > deadline:
                stop = True
            if world > 1:  # every rank stops at the same step
                flag = torch.tensor([1.0 if stop else 0.0])
                dist.all_reduce(flag, op=dist.ReduceOp.MAX)
                stop = bool(flag.item() > 0)
            if stop:
                break
        if hasattr(bar, "close"):
            bar.close()
        sched.step()
        row = {"epoch": epoch + 1, "steps": steps, "lr": opt.param_groups[0]["lr"],
               **{k: round(v / max(steps, 1), 6) for k, v in sums.items()}}
        if rank == 0:
            val, t0 = None, time.perf_counter()
            if val_seqs:
                emb = Embedder(model, ecfg, dev)
                try:
                    val = validate(layout, val_seqs, emb, cfg.tracker, cfg.val_max_frames, ecfg.classes,
                                             deadline=deadline, cache=val_cache)
                    row.update(val_IDS=val["IDS"], val_AssA=round(val["AssA"], 6))
                except OutOfTime as e:
                    log(str(e))
                model.train()
                row.update(val_IDS_geometry=geometry["IDS"])
            score = None if val is None else (val["IDS"] if lower else val["AssA"])
            improved = score is not None and (best is None or (score < best if lower else score > best))
            if improved:
                best = score
            write_best = improved or not val_seqs or not best_path.exists()
            row.update(seconds=round(time.perf_counter() - t_start, 1), best=int(improved or not val_seqs))
            extra = {"epoch": epoch, "best": best, "metrics": row, "optimizer": opt.state_dict(),
                     "scheduler": sched.state_dict(), "train_config": cfgmod.to_dict(cfg), "validation": val,
                     "geometry_validation": geometry,
                     "distance_stats": None if val is None else val.get("distances")}
            save_checkpoint(last_path, model, ecfg, extra)
            if write_best:
                save_checkpoint(best_path, model, ecfg, {k: v for k, v in extra.items()
                                                         if k not in ("optimizer", "scheduler")})
            _append_csv(out / "metrics.csv", row)
            history.append(row)
            log(" ".join(f"{k}={v}" for k, v in row.items()))
            if val is not None:
                reserve = 1.5 * (time.perf_counter() - t0)
        if world > 1:
            dist.barrier()
        if stop:
            break
    if world > 1:
        dist.destroy_process_group()
    return {"best": best, "epochs": epoch + 1, "out": str(out), "history": history}


def _append_csv(path: Path, row: dict) -> None:
    new = not path.exists()
    with open(path, "a", newline="") as f:
        w = csv.DictWriter(f, fieldnames=CSV_FIELDS, extrasaction="ignore")
        if new:
            w.writeheader()
        w.writerow({k: ("" if row.get(k) is None else row.get(k)) for k in CSV_FIELDS})
        f.flush()


def load_train_config(path=None, overrides: dict | None = None) -> TrainConfig:
    cfg = cfgmod.load(TrainConfig, path, overrides)
    if cfg.val_metric.upper() not in ("IDS", "ASSA"):
        raise ValueError(f"val_metric must be IDS or AssA, got {cfg.val_metric!r}")
    if cfg.tracks_per_batch < 2:
        raise ValueError("tracks_per_batch must be >= 2 (the triplet loss needs negatives)")
    if math.isnan(cfg.lr) or cfg.lr <= 0:
        raise ValueError(f"lr must be > 0, got {cfg.lr}")
    return cfg
