"""`motskit train embed`: train the PointTrack embedder on a KITTI MOTS layout root."""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("embed", help="train the PointTrack embedder (batch-hard triplets on GT crops)",
                       description="Train the PointTrack embedding network with batch-hard triplets on the "
                                   "ground-truth tracks of a KITTI MOTS layout; after every epoch the val "
                                   "sequences are tracked (GT masks, ids stripped) and scored, and best.pt "
                                   "keeps the best. --resume reads OUT/last.pt as tensors and plain data only "
                                   "(weights_only).")
    p.add_argument("--data", required=True, help="KITTI MOTS root (instances_txt/ or instances/, training/image_02/)")
    p.add_argument("--config", default=None, help="YAML with TrainConfig fields (e.g. configs/embed_synth_cpu.yaml)")
    p.add_argument("--out", required=True, help="output folder: last.pt, best.pt, metrics.csv, run.json")
    p.add_argument("--resume", action="store_true", help="continue from OUT/last.pt")
    p.add_argument("--device", default=None, help="torch device (overrides the config)")
    p.add_argument("--epochs", type=int, default=None, help="override the config's epochs")
    p.add_argument("--max-minutes", type=float, default=None, help="wall-clock cap of the whole run, loading and validations included")
    p.add_argument("--seed", type=int, default=None, help="seed of sampling and initialisation (overrides the config)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args) -> int:
    from motskit.app.validation import track_and_evaluate
    from motskit.models.pointtrack.train import load_train_config, train

    over = {}
    for key, val in (("device", args.device), ("epochs", args.epochs), ("max_minutes", args.max_minutes),
                     ("seed", args.seed)):
        if val is not None:
            over[key] = val
    cfg = load_train_config(args.config, over)
    res = train(args.data, args.out, cfg, resume=args.resume, progress=not args.quiet, validate=track_and_evaluate)
    print(f"trained {res['epochs']} epochs -> {res['out']} (best {cfg.val_metric}: {res['best']})")
    return 0
