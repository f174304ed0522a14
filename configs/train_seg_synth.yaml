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
# Result of the committed checkpoint (measured 2026-12-12, this recipe as written, 2-core CPU
# otherwise idle, load ~2.4 = this run's 2 threads + loader): 4245 iterations (7 epochs) in
# 1741 s of training, 1748 s = 29.1 min wall clock for the whole command; final loss 0.815
# (focal 0.142, dice 0.225). `motskit eval-seg --split val` (180 frames, 2005 GT masks):
#   AP50 0.408 (car 0.566, pedestrian 0.251), AP 0.186, AP75 0.166 -- short of the 0.7 target.
# Other held-out sets (same checkpoint; old = the previous SGD checkpoint, 4860 iterations):
#   synth960 val                            new AP50 0.408  old 0.389  (AP75 0.166 vs 0.027;
#                                           pedestrian AP50 new 0.251, old 0.340)
#   seed-1 set, all 8 sequences (240 fr.)   new AP50 0.440  old 0.374
#     motskit synth --out synth960_seed1 --sequences 8 --frames 30 --size 960x288 --seed 1
#     motskit eval-seg --weights ... --data synth960_seed1 --split all
#   synth640 val (the old recipe's data)    new AP50 0.456  old 0.329
# Recall at IoU 0.5 on every 3rd synth960 val frame (667 GT; size = sqrt(box area) in the
# 960x288 frame, the network sees 2/3 of it): all 0.549 (car 0.618, pedestrian 0.304);
# <12 px 0.00, 12-20 0.09, 20-32 0.40, 32-64 0.76, >64 0.81.
#
# Short diagnostics (6 min each unless noted, 1 torch thread + loader, machine shared with
# two other jobs, load 2-6; AP50 on every 3rd frame of the val split named):
#   SGD 0.01, cosine, w16, synth640 data        700 it (6.4 min)  0.121 (synth640 val)
#   AdamW 1e-3, cosine, w16, synth640 data      700 it (8.2 min)  0.167 (synth640 val)
#   on synth960 data / val from here:
#   AdamW 1e-3, net 640x192, w16                572 it            0.139
#   AdamW 1e-3, net 960x288, w16                340 it            0.095  (fewer steps lose)
#   AdamW 3e-3, w16                             637 it            0.180
#   AdamW 6e-3, w16                             543 it            0.135
#   AdamW 3e-3, w32                             670 it            0.201
#   AdamW 3e-3, w32, sigma 0.3                  705 it            0.252  <- this recipe
#   AdamW 3e-3, w32, sigma 0.5                  615 it            0.194
#   AdamW 2e-3, w32, sigma 0.3                  611 it            0.216
# Ceilings at the network input (synth640 val, 60 frames): 0.90 of GT objects own a positive
# cell and 0.84 survive the stride-4 mask features at IoU 0.5 (0.80 both); a 960x288 network
# on synth960 val would have 0.997 and 0.955 (not measured for this 640x192 one). The model is far below either: it is under-trained, and the
# short runs above favour more steps over resolution or width.
#
# History: the previous checkpoint (SGD lr 0.01, w16, sigma 0.2, 640x192 data of the
# generator's first version, 4860 iterations in 27.4 min) gave AP50 0.365 on its own val set.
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
