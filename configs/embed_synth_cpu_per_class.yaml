# The bundled embedder src/motskit/weights/pointtrack_synth_cpu.pt: per-class networks
# (ModuleDict, the paper's choice; they won the comparison with embed_synth_cpu.yaml's
# class-conditioned one) at a quarter of the spec's widths, 128 + 64 points, 16 tracks x 3
# crops per class and step. max_minutes caps the WHOLE run's wall clock (data loading and
# every validation included; checked inside the step loop, with the next validation's time
# reserved, and a validation running at the deadline is abandoned).
# Data:  motskit synth --out /tmp/pt_synth --sequences 12 --frames 80 --scenario mixed --seed 7 --val-fraction 0.34
#   (run at 13:04 UTC with the generator of that time: 86 car + 148 pedestrian train tracks;
#   today's generator writes different sequences from the same command, with far fewer
#   pedestrian tracks: 86 + 53, and a model trained on those did worse, see below)
# Train: OMP_NUM_THREADS=1 nice -n 5 motskit train embed --data /tmp/pt_synth --config configs/embed_synth_cpu_per_class.yaml --out /tmp/pt_run_pc3
# Held-out test (crossing look-alikes): motskit synth --out /tmp/pt_synth_test --sequences 4 --frames 80 --scenario crossing --seed 101 --val-fraction 0.25
#   then: benchmarks/embed_points.py --data /tmp/pt_synth_test --embedder CKPT --tracker {pointtrack,default}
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
