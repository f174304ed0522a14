"""Embedding network: the spec's layer sizes (parameter count), any point count, padding
masks, permutation invariance, per-class routing and class conditioning."""

from __future__ import annotations

import pytest
import torch

from motskit.models.pointtrack.config import EmbedderConfig
from motskit.models.pointtrack.embedder import build_model
from motskit.models.pointtrack.network import PointTrackNet


def conv(cin, cout, bn):
    return cin * cout + cout + (2 * cout if bn else 0)


def chain(chs, bn):
    return sum(conv(a, b, bn) for a, b in zip(chs[:-1], chs[1:]))


def spec_param_count(num_classes=0):
    """Spec §2 table, counted by hand."""
    n = chain([2, 64, 128, 256], True) + chain([3, 64, 128, 256], True)  # fg offset / colour
    n += 2 * (chain([512, 256, 512], True) + conv(512, 64, False))  # heads A, B
    n += conv(128, 1, False)  # attention
    n += chain([2, 64, 128, 128], False) + chain([3, 64, 128, 256], False) + chain([3, 64, 128, 128], False)
    n += chain([512, 256, 512, 256], False)  # env fusion
    n += (64 + 64 + 512 + 256 + 64 + num_classes) * 256 + 256 + 256 * 32 + 32  # fusion MLP
    return n


def inputs(b, p, q, seed=0):
    g = torch.Generator().manual_seed(seed)
    return torch.rand(b, p, 5, generator=g), torch.rand(b, q, 8, generator=g), torch.rand(b, 64, generator=g)


def test_parameter_count_matches_spec():
    assert sum(x.numel() for x in PointTrackNet().parameters()) == spec_param_count()
    assert sum(x.numel() for x in PointTrackNet(num_classes=2).parameters()) == spec_param_count(2)


@pytest.mark.parametrize("p,q", [(1000, 500), (37, 5), (1, 1)])
def test_any_point_count(p, q):
    net = PointTrackNet().eval()
    with torch.no_grad():
        out = net(*inputs(3, p, q))
    assert out.shape == (3, 32) and torch.isfinite(out).all()


def test_padding_mask_and_permutation_invariance():
    torch.manual_seed(0)
    net = PointTrackNet().eval()
    fg, env, box = inputs(2, 20, 10)
    with torch.no_grad():
        ref = net(fg, env, box)
        perm = net(fg[:, torch.randperm(20)], env[:, torch.randperm(10)], box)
        pad_fg = torch.cat([fg, 50 * torch.rand(2, 7, 5)], dim=1)
        pad_env = torch.cat([env, 50 * torch.rand(2, 3, 8)], dim=1)
        fm = torch.zeros(2, 27, dtype=torch.bool); fm[:, :20] = True
        em = torch.zeros(2, 13, dtype=torch.bool); em[:, :10] = True
        padded = net(pad_fg, pad_env, box, fm, em)
        unmasked = net(pad_fg, pad_env, box)
    torch.testing.assert_close(perm, ref, atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(padded, ref, atol=1e-5, rtol=1e-5)
    assert (unmasked - ref).abs().max() > 1e-3  # the padding would matter without the mask


def test_per_class_routing_and_conditioning():
    torch.manual_seed(0)
    cfg = EmbedderConfig(mode="per_class")
    model = build_model(cfg).eval()
    assert set(model.nets.keys()) == {"1", "2"}
    fg, env, box = inputs(4, 12, 6)
    classes = torch.tensor([1, 2, 10, 1])
    with torch.no_grad():
        out = model(fg, env, box, classes)
        car = model.nets["1"](fg[[0, 3]], env[[0, 3]], box[[0, 3]])
        ped = model.nets["2"](fg[[1]], env[[1]], box[[1]])
    torch.testing.assert_close(out[[0, 3]], car)
    torch.testing.assert_close(out[[1]], ped)
    assert torch.count_nonzero(out[2]) == 0  # ignore regions have no model
    cond = build_model(EmbedderConfig(mode="conditioned")).eval()
    with torch.no_grad():
        a = cond(fg[:1], env[:1], box[:1], torch.tensor([1]))
        b = cond(fg[:1], env[:1], box[:1], torch.tensor([2]))
    assert (a - b).abs().max() > 0  # the class input changes the embedding
    with pytest.raises(ValueError, match="one-hot"):
        cond.net(fg, env, box)


def test_gradients_flow_through_all_branches():
    net = PointTrackNet()
    fg, env, box = inputs(4, 16, 8)
    net(fg, env, box).pow(2).sum().backward()
    for name, prm in net.named_parameters():
        assert prm.grad is not None and torch.isfinite(prm.grad).all(), name


def test_width_multiplier_shrinks_the_network():
    small = PointTrackNet(width=0.25)
    n_small = sum(x.numel() for x in small.parameters())
    assert n_small < spec_param_count() / 10
    with torch.no_grad():
        assert small.eval()(*inputs(2, 9, 4)).shape == (2, 32)
