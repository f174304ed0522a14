"""The branched ERFNet (layout, channel order, BatchNorm eps, padding) and the SE loss on a
hand-computed case."""

import math

import numpy as np
import pytest
import torch

from motskit.models.spatial_embeddings.config import SEConfig
from motskit.models.spatial_embeddings.loss import SELossConfig, SETarget, lovasz_hinge, make_target, se_loss
from motskit.models.spatial_embeddings.network import BranchedERFNet, Downsampler, NonBottleneck1D
from motskit.models.spatial_embeddings.segmenter import preprocess_images


def test_published_layout_and_size():
    net = BranchedERFNet((4, 1))
    sd = net.state_dict()
    assert sd["encoder.initial_block.conv.weight"].shape == (13, 3, 3, 3)
    assert sd["decoders.0.output_conv.weight"].shape == (16, 4, 2, 2)
    assert sd["decoders.1.output_conv.weight"].shape == (16, 1, 2, 2)
    assert sd["encoder.output_conv.weight"].shape == (5, 128, 1, 1)
    assert {k.split(".")[2] for k in sd if k.startswith("encoder.layers.")} == {str(i) for i in range(15)}
    assert "encoder.layers.6.conv.weight" in sd and "encoder.layers.0.bn.running_var" in sd
    assert "encoder.layers.14.conv1x3_2.weight" in sd and "decoders.1.layers.3.conv.weight" in sd
    assert abs(sum(p.numel() for p in net.parameters()) / 1e6 - 2.25) < 0.01
    assert all(m.eps == 1e-3 for m in net.modules() if isinstance(m, torch.nn.BatchNorm2d))
    dil = [m.conv3x1_2.dilation[0] for m in net.encoder.layers if isinstance(m, NonBottleneck1D)]
    assert dil == [1] * 5 + [2, 4, 8, 16] * 2
    assert [m.conv1x3_2.padding for m in net.encoder.layers[7:11]] == [(0, 2), (0, 4), (0, 8), (0, 16)]


def test_output_channel_order_and_shape():
    net = BranchedERFNet((4, 2)).eval()
    with torch.no_grad():
        for d, bias in ((0, [1.0, 2.0, 3.0, 4.0]), (1, [5.0, 6.0])):
            net.decoders[d].output_conv.weight.zero_()
            net.decoders[d].output_conv.bias.copy_(torch.tensor(bias))
        out = net(torch.rand(1, 3, 16, 24))
    assert out.shape == (1, 6, 16, 24)
    assert torch.equal(out[:, :, 5, 7], torch.tensor([[1.0, 2, 3, 4, 5, 6]]))
    with pytest.raises(ValueError, match="divisible by 8"):
        net(torch.rand(1, 3, 14, 24))


def test_downsampler_concat_order():
    ds = Downsampler(3, 16).eval()
    with torch.no_grad():
        ds.conv.weight.zero_()
        ds.conv.bias.fill_(-1.0)  # conv channels come first and are zeroed by the ReLU
    x = torch.rand(1, 3, 8, 8)
    y = ds(x)
    bn_scale = 1 / math.sqrt(1 + 1e-3)  # fresh BN: mean 0, var 1, eps 1e-3
    assert torch.allclose(y[:, 13:], torch.nn.functional.max_pool2d(x, 2) * bn_scale, atol=1e-6)
    assert torch.equal(y[:, :13], torch.zeros_like(y[:, :13]))


def test_preprocess_rgb_unit_range_edge_padding():
    img = np.zeros((10, 12, 3), dtype=np.uint8)
    img[..., 0] = 255  # blue in BGR
    img[9, :, 1] = 100  # last row green
    x, sizes = preprocess_images([img], SEConfig(pad_to=None))
    assert x.shape == (1, 3, 16, 16) and sizes == [(10, 12)]
    assert torch.all(x[0, 2] == 1.0) and torch.all(x[0, 0] == 0.0)  # RGB order: blue last
    assert torch.allclose(x[0, 1, 9:, :], torch.full((7, 16), 100 / 255))  # bottom edge replicated
    x, _ = preprocess_images([img], SEConfig())
    assert x.shape == (1, 3, 384, 1248)


def test_init_output_biases():
    net = BranchedERFNet((4, 1))
    net.init_output(2)
    conv = net.decoders[0].output_conv
    assert torch.equal(conv.bias, torch.tensor([0.0, 0.0, 1.0, 1.0]))
    assert float(conv.weight.detach().abs().sum()) == 0.0


def test_lovasz_hinge_two_pixels():
    # errors 1 - l*s: pixel 0 (label 1, logit 1) -> 0, pixel 1 (label 0, logit 0.5) -> 1.5;
    # sorted [1.5, 0], Jaccard gradient [0.5, 0.5] -> 0.75
    assert float(lovasz_hinge(torch.tensor([1.0, 0.5]), torch.tensor([1, 0]))) == pytest.approx(0.75)


@pytest.mark.parametrize("ignore_last", [False, True])
def test_loss_hand_computed(ignore_last):
    # 1 x 3 image, one car instance on pixels 0 and 1, offsets 0 (e = grid), sigma 0.1 / -0.1
    # (mean 0: bandwidth 1), seed logits 0 (seed 0.5).
    u = 2 / 2047
    pred = torch.zeros(1, 5, 1, 3)
    pred[0, 2, 0, :2] = torch.tensor([0.1, -0.1])
    pred[0, 3, 0, :2] = torch.tensor([0.1, -0.1])
    masks = torch.tensor([[[True, True, False]]])
    tgt = SETarget(masks, torch.tensor([0]), torch.tensor([[False, False, ignore_last]]))
    loss, parts = se_loss(pred, [tgt], n_sigma=2, cfg=SELossConfig(), parts=True)
    c = u / 2  # centre x of the mask
    phi = [math.exp(-((0 - c) ** 2)), math.exp(-((u - c) ** 2)), math.exp(-((2 * u - c) ** 2))]
    # Lovasz: errors (1 - l0, 1 - l1, 1 + l2); sorted p2, p0, p1; gradient 1/3 each
    logits = [2 * p - 1 for p in phi]
    inst = ((1 + logits[2]) + (1 - logits[0]) + (1 - logits[1])) / 3
    var = 0.01  # mean of (0.1 - 0)^2 over 2 pixels x 2 channels
    seed = (200 * ((0.5 - phi[0]) ** 2 + (0.5 - phi[1]) ** 2) + (10 if ignore_last else 1) * 0.25) / 3
    assert parts["instance"] == pytest.approx(inst, rel=1e-5)
    assert parts["variance"] == pytest.approx(var, rel=1e-5)
    assert parts["seed"] == pytest.approx(seed, rel=1e-5)
    assert float(loss) == pytest.approx(inst + 10 * var + seed, rel=1e-5)


def test_loss_gradients_and_targets():
    net = BranchedERFNet((4, 1))
    net.init_output(2)
    x = torch.rand(2, 3, 16, 24)
    m = np.zeros((2, 16, 24), dtype=bool)
    m[0, 2:8, 3:10] = True
    m[1, 9:14, 12:20] = True
    t0 = make_target(m, [1, 2], (1,))  # the pedestrian is not a class of this model
    assert len(t0.masks) == 1 and t0.labels.tolist() == [0]
    t1 = make_target(np.zeros((0, 16, 24), bool), [], (1,))
    loss = se_loss(net(x), [t0, t1])
    loss.backward()
    assert torch.isfinite(loss) and net.decoders[0].output_conv.weight.grad.abs().sum() > 0
