# SOLOv2 on `motskit synth` data, trained on a CPU in under 30 minutes: the recipe behind
# src/motskit/weights/solov2_tiny_synth.pt.
#
# Data (640x192: KITTI's aspect ratio at about half its resolution; 24 sequences x 30
# frames, the last 6 sequences are val.seqmap and never seen in training):
#   motskit synth --out synth640 --sequences 24 --frames 30 --size 640x192 --seed 0
# Train (1 torch thread + 1 loader worker, nice'd; the 2-core machine was shared):
#   nice -n 10 motskit train seg --data synth640 --config configs/train_seg_synth.yaml --out runs/seg_synth
# Evaluate on the held-out sequences:
#   motskit eval-seg --weights src/motskit/weights/solov2_tiny_synth.pt --data synth640 --split val
#
# Result of the committed checkpoint (measured, 2026-12-12 15:19 UTC, this recipe as written,
# machine otherwise idle, 2 torch threads + 1 loader worker): 4860 iterations (18 epochs) in
# 1643 s = 27.4 min; final loss 0.87 (focal 0.15, dice 0.24). `motskit eval-seg --split val`:
# AP50 0.365 (car 0.430, pedestrian 0.301), AP 0.140, AP75 0.092 -- still short of 0.7.
#
# Earlier run (the first bundled checkpoint; 7 epochs, lr step at 5, 1 thread, on a machine
# shared by several training jobs): 1890 iterations (7 epochs) in 1587 s = 26.5 min wall clock; final loss
# 1.05 (focal 0.19, dice 0.29). Mask AP on the 6 held-out val sequences (180 frames, 2367
# GT masks): AP50 0.257 (car 0.325, pedestrian 0.189), AP 0.089, AP75 0.054 -- well short
# of the 0.7 target. Recall at IoU 0.5 by object size sqrt(box area): <12 px 0.02, 12-20
# 0.29, 20-32 0.44, 32-64 0.70, >64 0.75 (half the GT is under 20 px at 640x192).
# The checkpoint was trained on data from the generator's first version (Python API,
# SynthConfig(width=640, height=192, frames=30, sequences=24, seed=0), 12:59 UTC, before the
# moving-camera commits); the `motskit synth` command above now writes other sequences, on
# whose val split the same checkpoint gives AP50 0.239 (AP 0.066, AP75 0.017).
# Tried and worse: batch 4, lr 0.015, 5 epochs, fp32 (stopped at epoch 3, AP50 0.079 on
# every 5th val frame, ~3 s/step); this recipe with lr 0.015 and steps [4, 6] (AP50 0.206
# vs 0.269 for this one on every 5th val frame).
#
# Model: the narrow R18 `tiny` preset (1.3M parameters, ~5 MB), random init (no ImageNet
# weights offline). The light scale ranges are halved because the input short side is 192
# instead of 448 (objects are about half as big as the ranges were made for).
# LR: the spec's COCO recipe is 0.01 for 16 images, i.e. 0.00125 for our batch of 2 by
# linear scaling; training from scratch on a short schedule we use 8x that (0.01) with a
# 100-iteration warmup, x0.1 after epoch 5 of 7 (270 iterations per epoch), gradient
# clipping at 35. The seed paper's 0.05 (StepLR) is for an unstated batch size and
# COCO-pretrained weights. Batch 2 rather than 4: twice the updates in the same CPU time.
# bfloat16 autocast on the CPU (AMX): ~1.5x faster steps. max_minutes caps the wall clock
# at the 30-minute budget (the run stops after the step that passes it and saves).
model_preset: tiny
model:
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
epochs: 18
batch_size: 2
lr: 0.01
momentum: 0.9
weight_decay: 0.0001
warmup_iters: 100
warmup_ratio: 0.01
lr_steps: [14]
lr_gamma: 0.1
grad_clip: 35.0
amp: true
cpu_bf16: true
seed: 0
log_every: 10
num_threads: 2
max_minutes: 28.0
