"""The windowed final upsampling (`_binary_masks_windowed`) gives exactly the masks of the
full-frame reference (`_upsample_masks(...) > thr`: x4 bilinear, crop, bilinear resize)."""

from __future__ import annotations

import pytest
import torch

import motskit.models.solov2.postprocess as pp

METAS = [
    {"pad_shape": (232, 768), "img_shape": (232, 768), "ori_shape": (375, 1242)},  # light scale, KITTI
    {"pad_shape": (232, 768), "img_shape": (225, 746), "ori_shape": (375, 1242)},  # padding cropped
    {"pad_shape": (288, 960), "img_shape": (288, 960), "ori_shape": (288, 960)},  # no resize in stage 2
    {"pad_shape": (64, 96), "img_shape": (61, 90), "ori_shape": (200, 301)},  # upscaling stage 2
]


def _blobs(n, h4, w4, seed):
    g = torch.Generator().manual_seed(seed)
    yy, xx = torch.meshgrid(torch.arange(h4).float(), torch.arange(w4).float(), indexing="ij")
    cy, cx = torch.rand(n, generator=g) * h4, torch.rand(n, generator=g) * w4
    cy[:4] = torch.tensor([0.0, h4 - 1, h4 / 2, h4 - 1])  # at the borders and corners
    cx[:4] = torch.tensor([w4 - 1, 0.0, 0.0, w4 - 1])
    sy, sx = 0.3 + torch.rand(n, generator=g) * h4 / 6, 0.3 + torch.rand(n, generator=g) * w4 / 8
    d = ((yy - cy[:, None, None]) / sy[:, None, None]) ** 2 + ((xx - cx[:, None, None]) / sx[:, None, None]) ** 2
    soft = torch.exp(-d) * (0.4 + 0.6 * torch.rand(n, 1, 1, generator=g))
    soft = soft + 0.05 * torch.rand(soft.shape, generator=g)  # texture: many values near thr
    soft[-1] = 0.2  # nothing above thr
    soft[-2] = 0.9  # everything above thr
    return soft.clamp(0, 1)


@pytest.mark.parametrize("meta", METAS)
@pytest.mark.parametrize("thr", [0.5, 0.3, 0.0])
def test_windowed_equals_full_frame_reference(meta, thr):
    ph, pw = meta["pad_shape"]
    soft = _blobs(12, ph // 4, pw // 4, seed=ph + int(thr * 10))
    ref = pp._upsample_masks(soft, meta) > thr
    got = pp._binary_masks_windowed(soft, meta, thr)
    assert got.dtype == torch.bool and got.shape == ref.shape
    assert torch.equal(got, ref), f"{(got != ref).sum().item()} pixels differ"


def test_empty_input():
    meta = METAS[0]
    got = pp._binary_masks_windowed(torch.zeros((0, 58, 192)), meta, 0.5)
    assert got.shape == (0, 375, 1242)
