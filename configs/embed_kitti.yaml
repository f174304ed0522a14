# PointTrack's recipe (spec §3) on the real KITTI MOTS: one full-width network per class,
# 1000 + 500 points, 24 tracks x 3 crops, Adam 2e-3 / wd 1e-4, MultiStepLR [20, 30] x0.1,
# 35 epochs of 500 steps, selection by val IDS. Meant for a GPU:
#   torchrun --nproc_per_node=N -m motskit.cli.main train embed --data KITTI_MOTS_ROOT \
#       --config configs/embed_kitti.yaml --out runs/embed_kitti --device cuda
embedder:
  classes: [car, pedestrian]
  mode: per_class
  points: {n_fg: 1000, n_env: 500}
train_sequences: ["0000", "0001", "0003", "0004", "0005", "0009", "0011", "0012", "0015", "0017", "0019", "0020"]
val_sequences: ["0002", "0006", "0007", "0008", "0010", "0013", "0014", "0016", "0018"]
tracks_per_batch: 24
steps_per_epoch: 500
epochs: 35
milestones: [20, 30]
frame_cache: 3000
tracker: default
val_metric: IDS
