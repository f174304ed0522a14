# SOLOv2 on `motskit synth` data, trained on a CPU in under 30 minutes: the recipe behind
# src/motskit/weights/solov2_tiny_synth.pt.
#
# Data (960x288 frames, 48 sequences x 30 frames; the last 6 sequences are val.seqmap and
# never seen in training; the network runs at 640x192, see augment / test_scale):
#   motskit synth --out synth960 --sequences 48 --frames 30 --size 960x288 --seed 0 --val-fraction 0.125
# Train (2 torch threads + 1 loader worker, on the otherwise idle 2-core CPU):
#   nice -n 5 motskit train seg --data synth960 --config configs/train_seg_synth.yaml --out runs/seg_synth
# Evaluate on the held-out sequences:
#   motskit eval-seg --weights src/motskit/weights/solov2_tiny_synth.pt --data synth960 --split val
#
# RESULT: (filled in after the final run)
#
# Model: the `tiny` preset (R18, 64-channel FPN/heads) with a 32-channel first ResNet stage
# instead of 16, random init (no ImageNet weights offline). Scale ranges halved because the
# network's short side is 192 instead of 448.
# Optimiser: AdamW lr 0.003 (wd 1e-4), 100-iteration linear warmup, cosine decay to 0 over
# the wall-clock budget (schedule_clock: time, so the decay ends when max_minutes does,
# whatever the machine's speed), gradient clipping at 35. bfloat16 autocast on the CPU.
model_preset: tiny
model:
  backbone_width: 32
  sigma: 0.3           # centre region (spec 0.2): more positive cells per object, faster learning
  scale_ranges: [[1, 28], [14, 56], [28, 112], [56, 224], [112, 448]]
  test_scale: [640, 192]
augment:
  short_sizes: [160, 176, 192, 208, 224]
  max_long: 768
  flip_prob: 0.5
  brightness: 0.2
  contrast: 0.2
  saturation: 0.2
  hue: 0.0             # hue jitter is slow on the CPU (HSV round trip)
train_split: train
frame_stride: 1
num_workers: 1         # data + targets in one worker process, overlapping the step
epochs: 100            # never reached: max_minutes ends the run
batch_size: 2
optimizer: adamw
lr: 0.003
weight_decay: 0.0001
lr_schedule: cosine
schedule_clock: time
min_lr_ratio: 0.0
warmup_iters: 100
warmup_ratio: 0.01
grad_clip: 35.0
amp: true
cpu_bf16: true
seed: 0
log_every: 10
num_threads: 2
max_minutes: 29.0
