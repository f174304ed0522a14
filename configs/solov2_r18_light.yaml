# SOLOv2 light-448 ResNet-18 (WXinlong solov2_light_448_r18_fpn_8gpu_3x; mmdet
# solov2_light_r18_fpn_3x_coco). Defaults of SOLOv2Config are the light model; KITTI
# 1242x375 frames test at 768x232 (test_scale (768, 448)).
backbone: resnet18
