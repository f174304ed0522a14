# SOLOv2 light-448 ResNet-34: the seed paper's "SOLOv2 ResNet34" (inferred light; see
# shared/spec/solov2.md section 7). Light defaults: towers 2 x 256, E=128, scale ranges
# (1,56)...(224,896), test_scale (768, 448) -> KITTI 1242x375 tests at 768x232.
backbone: resnet34
