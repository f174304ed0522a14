"""`motskit train seg`: train a segmenter, SOLOv2 (default; motskit.models.solov2.train) or
Spatial Embeddings (`--model spatial-embeddings`; motskit.models.spatial_embeddings.train),
on the same data paths, resumable, DDP under torchrun."""

from __future__ import annotations


def register(tsub) -> None:
    p = tsub.add_parser("seg", help="train a segmenter (SOLOv2 or Spatial Embeddings)",
                        description="Train SOLOv2 or Spatial Embeddings on a KITTI MOTS layout root (KITTI "
                                    "MOTS, `motskit synth` output) or a COCO / KINS JSON, classes merged to car "
                                    "and pedestrian. Writes resumable checkpoints, metrics.csv and run.json to "
                                    "--out; under torchrun every rank trains (DDP, gloo on CPU, nccl on GPU).")
    p.add_argument("--model", default="solov2", choices=("solov2", "spatial-embeddings"),
                   help="which segmenter (default solov2); the recipe YAML is that model's")
    p.add_argument("--data", required=True,
                   help="dataset root in the KITTI MOTS layout (also `motskit synth` output) or a COCO/KINS .json")
    p.add_argument("--config", default=None, help="training recipe YAML (configs/train_seg_*.yaml)")
    p.add_argument("--out", required=True, help="output folder (checkpoints, metrics.csv, run.json)")
    p.add_argument("--resume", action="store_true", help="continue from OUT/checkpoint_last.pt")
    p.add_argument("--device", default="cpu", help="cpu, cuda, cuda:1 ... (torchrun: one GPU per rank)")
    p.add_argument("--epochs", type=int, default=None, help="override the recipe's epochs")
    p.add_argument("--init-weights", default=None, metavar="CKPT",
                   help="start from this motskit SOLOv2 checkpoint (fine-tune; e.g. `motskit convert` output)")
    p.add_argument("--quiet", "--no-progress", dest="quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def _run_se(args) -> int:
    from motskit.config import load
    from motskit.models.spatial_embeddings.train import SETrainConfig, train

    if args.init_weights:
        raise ValueError("--init-weights is for SOLOv2; start a Spatial Embeddings run from scratch")
    cfg = load(SETrainConfig, args.config, {"epochs": args.epochs} if args.epochs is not None else None)
    res = train(cfg, args.data, args.out, device=args.device, resume=args.resume, progress=not args.quiet)
    last = res["last"]
    print(f"trained {res['epochs']} epochs, {res['iterations']} iterations in {res['seconds']:.0f} s; "
          f"last loss {last.get('loss', float('nan')):.4f} (instance {last.get('instance', float('nan')):.4f}, "
          f"variance {last.get('variance', float('nan')):.4f}, seed {last.get('seed', float('nan')):.4f})")
    print(f"checkpoint: {res['checkpoint']}")
    return 0


def run(args) -> int:
    if getattr(args, "model", "solov2") == "spatial-embeddings":
        return _run_se(args)
    from motskit.config import load
    from motskit.models.solov2.train import TrainSegConfig, train

    overrides = {k: v for k, v in (("epochs", args.epochs), ("init_weights", args.init_weights)) if v is not None}
    cfg = load(TrainSegConfig, args.config, overrides or None)
    res = train(cfg, args.data, args.out, device=args.device, resume=args.resume,
                progress=not args.quiet)
    last = res["last"]
    print(f"trained {res['epochs']} epochs, {res['iterations']} iterations in {res['seconds']:.0f} s; "
          f"last loss {last.get('loss', float('nan')):.4f} (cate {last.get('loss_cate', float('nan')):.4f}, "
          f"mask {last.get('loss_mask', float('nan')):.4f})")
    print(f"checkpoint: {res['checkpoint']}")
    return 0
