# SOLOv2 on `motskit synth` data, trained on a CPU in under 30 minutes: the recipe behind
# src/motskit/weights/solov2_tiny_synth.pt.
#
# Data (960x288 frames, 48 sequences x 30 frames; the last 6 sequences are val.seqmap and
# never seen in training):
#   motskit synth --out synth960 --sequences 48 --frames 30 --size 960x288 --seed 0 --val-fraction 0.125
# Train (2 torch threads, data loaded in the main process, on the otherwise idle 2-core CPU):
#   nice -n 5 motskit train seg --data synth960 --config configs/train_seg_synth.yaml --out runs/seg_synth
# Evaluate on the held-out sequences (and on a second generator seed):
#   motskit eval-seg --weights src/motskit/weights/solov2_tiny_synth.pt --data synth960 --split val
#   motskit synth --out synth960_seed1 --sequences 8 --frames 30 --size 960x288 --seed 1
#   motskit eval-seg --weights src/motskit/weights/solov2_tiny_synth.pt --data synth960_seed1 --split all
#
# Since the checkpoint: `cache: true` (decoded frames and bit-packed masks kept in memory from
# the second epoch on) and crops done as one crop-and-resize of the original frame (same
# samples in distribution, other random draws): data + targets 53-58 -> 25-27 ms per batch
# (2 threads, measured 23:20 UTC). A wall-clock budget makes the iteration count depend on
# the machine's speed: the training step alone measured 0.151 s/it in session 4 and 0.193
# s/it at 23:20 UTC on the same 2-core machine (shared host), so reruns vary.
# This recipe as written now (cache, crop-and-resize), run 23:30-00:00 UTC, nothing else
# running: 7545 iterations (crops from 3780, as before; the crop phase 11% faster), final
# loss 0.544 (was 0.662), but val AP50 0.590 (car 0.652, pedestrian 0.528), AP 0.262, AP75
# 0.206; seed-1 0.573 (car 0.733, pedestrian 0.413) -- no better than the committed
# checkpoint (0.601 / 0.597), which stays: 10% more iterations are within the run-to-run
# spread, and a lower training loss did not carry over to held-out AP.
# 2026-12-13 (the same machine ran 2.7x slower: the step alone 0.41-0.46 s/it): this recipe
# with max_minutes 12, 1512 iterations: val AP50 0.282; the same with ema_decay 0.998 (1424
# iterations): 0.217 -- weight averaging does not help a short cosine-to-zero run, so it stays
# off. From the committed checkpoint, 600 iterations (init_weights, lr 1e-3 cosine) of these
# crops: 0.635 on every 3rd val frame (as is: 0.620); of crops at scale 1.33-1.67 tested at
# 1440x432 with grids x2.25: 0.496. Train split (every 7th frame) 0.628 vs val 0.601: not
# overfitting; without any false positive AP50 would be 0.71 (recall-bound: the missed GT
# mostly have a detection with IoU 0.1-0.5, small or occluded objects).
# Result of the committed checkpoint (measured 2026-12-12, this recipe as written, run
# 20:55-21:25 UTC on the 2-core CPU with nothing else running, load 1.9-2.0 = the run's 2
# threads): 6878 iterations (11 epochs; crops from iteration 3780, epoch 7) in 1740 s of
# training, 1743 s wall clock for the whole command; final loss 0.662 (focal 0.130, dice
# 0.177). `motskit eval-seg --split val` (180 frames, 2005 GT masks):
#   AP50 0.601 (car 0.623, pedestrian 0.580), AP 0.263, AP75 0.202 -- short of the 0.7 target.
#   seed-1 set, all 8 sequences (240 frames, 2733 GT): AP50 0.597 (car 0.741, pedestrian
#   0.452), AP 0.295, AP75 0.260.
# The same recipe with a loader worker (num_workers 1), run 19:35-20:04 while other jobs
# shared the CPU, made 4498 iterations (0.39 s/it against 0.25 here) and gave val AP50 0.525
# (car 0.606, pedestrian 0.443), seed-1 0.521: on 2 cores the worker and whatever else runs
# take the step's cores (60 iterations, idle CPU: 0.208 s/it without a worker, 0.231 with
# one, 0.306-0.316 with one and OMP_WAIT_POLICY=PASSIVE; the step alone on prepared batches
# 0.151 s/it; torch.compile: 0.158 s/it after an 87 s first step, so no gain).
# Switching to crops at 35% of the budget instead of 50% (iteration 2520, the old switch
# point; run 21:35-22:04, same conditions, 6427 iterations): val AP50 0.577 (car 0.620,
# pedestrian 0.533), seed-1 0.569; at 65% (iteration 4410; run 22:14-22:43, 6508 iterations):
# val 0.565 (car 0.630, pedestrian 0.501), seed-1 0.555 -- both worse, so the switch stays
# at 50% (caveats: one run each, and both made 5-6% fewer iterations than the committed run).
# Inference settings on a third set (seed 2, 8 sequences, every 3rd frame; committed
# checkpoint of 20:04, AP50 0.546 as is): score_thr 0.05 + update_thr 0.03 0.546, mask_thr
# 0.4 / 0.6 0.542 / 0.544, Matrix NMS sigma 1 / 4 0.541 / 0.540, linear kernel 0.546, tested
# at 1200x360 (grids x1.875 / x1.5) 0.461 / 0.458: the defaults stay.
# Older checkpoint (whole frames only, tested at 640x192, 4245 iterations): val AP50 0.408
# (car 0.566, pedestrian 0.251), seed-1 0.440; the same weights tested at 800x240 (eval-seg
# --test-size 800x240): val 0.449, seed-1 0.464.
# Recall of the 20:04 checkpoint (AP50 0.525) at IoU 0.5, any score, every 3rd val frame
# (667 GT; size = sqrt(box area) in the 960x288 frame; a scratch script: best same-class IoU
# per GT): all 0.708 (car 0.715, pedestrian 0.682; previous 0.549, 0.618, 0.304); <12 px
# 0.07, 12-20 0.59, 20-32 0.66, 32-64 0.80, >64 0.82 (previous 0.00, 0.09, 0.40, 0.76,
# 0.81). The gap to 0.7 AP50 was then as much precision (score ranking, 17k detections on
# 180 frames) as recall.
#
# Diagnostics of session 3 (1 torch thread + loader, nice 10, CPU shared with two other
# jobs, load 0.8-3.0; AP50 on every 3rd synth960 val frame; "gN" = test grids x N; from
# scratch = this recipe's first phase unless noted, cosine over the iterations):
#   from scratch, 500 it:  whole frames          640x192 0.132, 800x240 0.163   (0.55 s/it)
#                          crops only            960x288 g1.5 0.126, g1 0.107   (0.51 s/it)
#   from scratch, 900 it:  whole frames          640x192 0.251, 800x240 0.244   (0.53 s/it)
#                          crops only            960x288 g1.5 0.205             (0.51 s/it)
#                          630 whole + 270 crop  960x288 g1.5 0.204, 640 0.200  (0.47 s/it)
#   previous checkpoint + 300 it (lr 1e-3 -> 0, cosine):
#                          whole frames          640 0.405, 800x240 0.468, 960 g1.5 0.327
#                          crops (scale ~1)      960 g1.5 0.509, g1.25 0.475, g1 0.453;
#                                                880x264 g1.375 0.499, 800x240 g1.25 0.497
#                          crops, scale 0.67-1.1 960 g1.5 0.457, 800x240 g1.25 0.459
#   previous checkpoint + 600 it, crops          960 g1.5 0.480
#   previous checkpoint as it is                 640 0.403, 800x240 0.456, 960 g1 0.295
# So: crops at the test scale help a trained model (+0.01..0.04 over its best whole-frame
# test size, run-to-run noise ~0.03) but not an early one; hence whole frames first, crops
# last. Untested: the switch point (0.5 was chosen, not measured).
# Profile of one step (1 thread, batch 2 at 704x224, bf16): forward 131 ms, loss 25 ms,
# backward 329 ms, optimizer 27 ms; fp32 873 ms total vs bf16 512 ms; channels_last 594 ms
# (slower backward); the loader needs 50-115 ms of CPU per batch in its own process (it
# keeps up). In bf16, dtype copies are 13% of the step and bilinear up/down-sampling 15%.
#
# History (AP50 on each recipe's own val split): SGD 0.01, w16, 640x192 data: 0.365; AdamW
# 3e-3, w32, sigma 0.3, whole frames at 640x192 on synth960: 0.408 (6-minute runs then:
# AdamW > SGD, lr 3e-3 > 2e-3 / 6e-3, width 32 > 16, sigma 0.3 > 0.2 / 0.5, net 640x192 >
# 960x288 at equal time).
# Recipe (two phases, one cosine schedule over the 29-minute wall-clock budget):
# - until 50% of the budget (the switch happens at the next epoch start): whole frames
#   resized to a short side of 160-224 (the network sees ~640x192, 2/3 of the frame);
# - from there on (augment_final): random 640x192 crops of the frame resized to a short side
#   of 256-320 (scale 0.89-1.11), the same pixels per step, objects 1.5x larger;
# - test on the whole 960x288 frame (scale 1, as in the crop phase) with the grids scaled by
#   1.5 (test_grids), so a grid cell covers as many pixels as in the crop phase (SOLO's grid
#   and CoordConv are relative to the input: without the scaled grids the same model loses
#   0.05 AP50, see below).
# Model: the `tiny` preset (R18, 64-channel FPN/heads) with a 32-channel first ResNet stage,
# random init (no ImageNet weights offline), sigma 0.3 (spec 0.2: more positive cells per
# object), scale ranges halved (short side 192 instead of 448).
# Optimiser: AdamW lr 0.003 (wd 1e-4), 100-iteration linear warmup, cosine decay to 0 over
# the wall-clock budget (schedule_clock: time), gradient clipping at 35, bfloat16 autocast.
model_preset: tiny
model:
  backbone_width: 32
  sigma: 0.3
  scale_ranges: [[1, 28], [14, 56], [28, 112], [56, 224], [112, 448]]
  test_scale: [960, 288]
  test_grids: [60, 54, 36, 24, 18]   # grids x 1.5 at test (training: 40, 36, 24, 16, 12)
augment:
  short_sizes: [160, 176, 192, 208, 224]
  max_long: 768
  flip_prob: 0.5
  brightness: 0.2
  contrast: 0.2
  saturation: 0.2
  hue: 0.0             # hue jitter is slow on the CPU (HSV round trip)
augment_final:
  short_sizes: [256, 272, 288, 304, 320]
  max_long: 1100
  crop: [192, 640]
  flip_prob: 0.5
  brightness: 0.2
  contrast: 0.2
  saturation: 0.2
  hue: 0.0
augment_final_from: 0.5
train_split: train
frame_stride: 1
num_workers: 0         # data + targets in the main process (a worker competes with the 2 torch threads for the 2 cores: 0.208 vs 0.231 s/it)
cache: true            # keep decoded frames + bit-packed masks in memory after the first epoch (~1.4 GB)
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
