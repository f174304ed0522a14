# Class-conditioned variant (one network with a one-hot class input) for the comparison with
# embed_synth_cpu_per_class.yaml (which gave the bundled weights); same data and budget:
# a quarter of the spec's widths, 128 + 64 points, 16 tracks x 3 crops per class and step,
# stopped after 12.5 minutes (when this comparison ran, the cap covered the training loop
# only; max_minutes now caps the whole run, validations included).
# Data:  motskit synth --out /tmp/pt_synth --sequences 12 --frames 80 --scenario mixed --seed 7 --val-fraction 0.34
# Train: OMP_NUM_THREADS=1 nice -n 10 motskit train embed --data /tmp/pt_synth --config configs/embed_synth_cpu.yaml --out /tmp/pt_run_cond
embedder:
  classes: [car, pedestrian]
  mode: conditioned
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
