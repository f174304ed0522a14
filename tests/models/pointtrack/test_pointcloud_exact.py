"""The "pointtrack" point cloud layout on a hand-computed frame (spec pointtrack.md §1)."""

import math

import numpy as np
import pytest
import torch

from motskit.models.pointtrack.config import POINTTRACK_CATEGORY_CODES, PointCloudConfig
from motskit.models.pointtrack.pointcloud import build_point_clouds

H, W = 7, 9


def frame():
    img = np.zeros((H, W, 3), np.uint8)
    for r in range(H):
        for c in range(W):
            img[r, c] = (r * 10 + c, 100 + r, 200 + c)  # B, G, R
    a = np.zeros((H, W), bool)
    a[2:7, 1:6] = True  # car A: rows 2..6 (touches the last row), cols 1..5
    b = np.zeros((H, W), bool)
    b[1:3, 6:8] = True  # car B: partly inside A's crop (column 6)
    c = np.zeros((H, W), bool)
    c[1, 0] = True  # a pedestrian inside A's crop
    return img, np.stack([a, b, c]), np.array([1, 1, 2])


def cfg(**kw):
    return PointCloudConfig(n_fg=3, n_env=4, layout="pointtrack", **kw)


def test_hand_computed_object():
    img, masks, classes = frame()
    pc = build_point_clouds(torch.from_numpy(img), torch.from_numpy(masks), torch.from_numpy(classes), cfg(),
                            select=torch.tensor([0]), fg_idx=torch.tensor([[0, 19, 7]]),
                            env_idx=torch.tensor([[0, 6, 7, 14]]))
    # tight box rows 2..7 (excl), cols 1..6: grown by int(0.2*5) = 1 each way, the ends
    # clipped to H-1 = 6 and W-1 = 8 -> crop rows 1..5, cols 0..6; mask pixels inside: rows
    # 2..5 x cols 1..5 = 20, centre (3.5, 3.0) (row 6 is outside the crop)
    assert int(pc.fg_count[0]) == 20 and int(pc.env_count[0]) == 15
    assert pc.centres[0].tolist() == [3.5, 3.0]
    fg_pts = [(2, 1), (5, 5), (3, 3)]  # ranks 0, 19, 7 of the row-major crop mask pixels
    for k, (r, c) in enumerate(fg_pts):
        want = [(r * 10 + c) / 255, (100 + r) / 255, (200 + c) / 255, (r - 3.5) / 128, (c - 3.0) / 128]
        assert pc.fg[0, k].tolist() == pytest.approx(want, abs=1e-7)
    # environment pixels (row-major): row 1 cols 0..6, then cols 0 and 6 of rows 2..5
    env_pts = [((1, 0), 0), ((1, 6), 2), ((2, 0), 0), ((5, 6), 0)]  # ped -> 0, car B -> 2
    for k, ((r, c), lab) in enumerate(env_pts):
        want = [(r * 10 + c) / 255, (100 + r) / 255, (200 + c) / 255, (r - 3.5) / 128, (c - 3.0) / 128,
                *POINTTRACK_CATEGORY_CODES[lab]]
        assert pc.env[0, k].tolist() == pytest.approx(want, abs=1e-7)
    # box code: inclusive box (1, 2, 5, 6) / (1242, 375) -> (cx, cy, w + 1, h + 1) x 100
    x0, y0, x1, y1 = 1 / 1242, 2 / 375, 5 / 1242, 6 / 375
    v = [(x0 + x1) / 2 * 100, (y0 + y1) / 2 * 100, (x1 - x0 + 1) * 100, (y1 - y0 + 1) * 100]
    a = [val / 1000 ** (k / 8) for val in v for k in range(8)]
    assert pc.box[0].tolist() == pytest.approx([math.sin(t) for t in a] + [math.cos(t) for t in a], abs=1e-6)


def test_exact_codes_and_sampling():
    assert POINTTRACK_CATEGORY_CODES[0] == (0.9479751586914062, 0.4561353325843811, 0.16707628965377808)
    assert POINTTRACK_CATEGORY_CODES[2] == (0.5455077290534973, -0.6193588972091675, -2.629554510116577)
    img, masks, classes = frame()
    args = (torch.from_numpy(img), torch.from_numpy(masks), torch.from_numpy(classes),
            PointCloudConfig(n_fg=1000, n_env=500, layout="pointtrack"))
    g = torch.Generator().manual_seed(0)
    pc = build_point_clouds(*args, g)
    assert pc.fg.shape == (3, 1000, 5) and pc.env.shape == (3, 500, 8) and pc.box.shape == (3, 64)
    # every foreground point is a mask pixel inside the crop, every environment point a crop
    # pixel outside the mask (object 0: crop rows 1..5, cols 0..6)
    r, c = pc.fg_pix[0] // W, pc.fg_pix[0] % W
    assert bool(torch.all(torch.from_numpy(masks[0])[r, c])) and int(r.max()) <= 5
    r, c = pc.env_pix[0] // W, pc.env_pix[0] % W
    assert not bool(torch.any(torch.from_numpy(masks[0])[r, c])) and int(r.min()) >= 1 and int(c.max()) <= 6
    again = build_point_clouds(*args, torch.Generator().manual_seed(0))
    assert torch.equal(pc.fg, again.fg) and torch.equal(pc.env, again.env)
    # the pedestrian's crop (rows 0..1, cols 0..0: 1 row, grown 0) has no environment pixel
    assert int(pc.env_count[2]) == 0 and float(pc.env[2].abs().sum()) == 0.0
