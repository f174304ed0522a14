# SOLOv2 light R34 (the seed paper's "SOLOv2 ResNet34") on KINS, 2 classes (car <- car,
# van, truck; pedestrian <- pedestrian, cyclist), inmodal masks. NOT run in this project
# (no KINS here, no GPU): a recipe following the spec's light-448 3x schedule.
#
#   motskit train seg --data KINS/update_train_2020.json --config configs/train_seg_kins.yaml \
#       --out runs/seg_kins --device cuda
#   torchrun --nproc_per_node 8 -m motskit.cli.main train seg --data ... --device cuda
#
# --data is the KINS COCO-style json; images are read from <json folder>/<coco_image_root>.
# LR: the spec's COCO recipe is 0.01 for 16 images (8 GPUs x 2); lr here is per global
# batch = batch_size x world size, so 0.00125 for one GPU with 2 images, 0.01 for 8 GPUs.
# The seed paper's StepLR initial lr 0.05 (batch unstated, COCO-pretrained start) would be
# lr: 0.05 with the same schedule; start from a converted COCO checkpoint (motskit convert
# --from solo SOLOv2_LIGHT_448_R34_3x.pth --out r34_coco.pt, then train seg --init-weights
# r34_coco.pt with init_exclude: ["head.cate_pred."] so the 2-class output layer starts
# fresh), or from ImageNet (pretrained_backbone: true).
model_preset: r34_light
model:
  pretrained_backbone: true
augment:
  short_sizes: [352, 384, 416, 448, 480, 512]
  max_long: 768
  flip_prob: 0.5
  brightness: 0.2
  contrast: 0.2
  saturation: 0.2
  hue: 0.0
coco_image_root: training/image_2
coco_categories: kins
num_workers: 4
epochs: 36
batch_size: 2
lr: 0.00125
momentum: 0.9
weight_decay: 0.0001
warmup_iters: 500
warmup_ratio: 0.01
lr_steps: [27, 33]
lr_gamma: 0.1
grad_clip: 35.0
amp: true
seed: 0
log_every: 50
