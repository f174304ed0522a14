# SOLOv2 standard ResNet-50 (WXinlong solov2_r50_fpn_8gpu_3x; mmdet solov2_r50_fpn_3x_coco).
# KITTI 1242x375 frames test at 1333x402 (test_scale (1333, 800)).
backbone: resnet50
scale_ranges: [[1, 96], [48, 192], [96, 384], [192, 768], [384, 2048]]
tower_convs: 4
tower_width: 512
kernel_channels: 256
test_scale: [1333, 800]
