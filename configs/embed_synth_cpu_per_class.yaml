# The bundled embedder src/motskit/weights/pointtrack_synth_cpu.pt was trained with THIS file
# (per-class networks won the comparison with embed_synth_cpu.yaml's class-conditioned one).
# Per-class networks (ModuleDict, the paper's choice) at a quarter of the spec's widths,
# 128 + 64 points, 16 tracks x 3 crops per class and step, stopped after 12.5 minutes of
# the training loop (checked per step; validations count).
# Data:  motskit synth --out /tmp/pt_synth --sequences 12 --frames 80 --scenario mixed --seed 7 --val-fraction 0.34
# Train: OMP_NUM_THREADS=1 nice -n 10 motskit train embed --data /tmp/pt_synth --config configs/embed_synth_cpu_per_class.yaml --out /tmp/pt_run_pc
# Bundled = /tmp/pt_run_pc/best.pt (epoch 6, val IDS 34 vs 101 geometry-only, first 40 frames of val 0008-0011).
# Held-out test: motskit synth --out /tmp/pt_synth_test --sequences 4 --frames 80 --scenario crossing --seed 101
embedder:
  classes: [car, pedestrian]
  mode: per_class
  points: {n_fg: 128, n_env: 64}
  net: {width: 0.25}
tracks_per_batch: 16
steps_per_epoch: 150
epochs: 30
milestones: [20, 26]
max_minutes: 12.5
val_max_frames: 40
threads: 1
tracker: pointtrack  # selection by val IDS with PointTrack's association (spec §4)
val_metric: IDS
