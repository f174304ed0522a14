"""The sampler's promise that every pixel of a box is exactly equally likely.

A candidate is a 31-bit draw r: the row comes from its low 16 bits and the column from its
high 15 bits, each by Lemire's multiply-shift with rejection, so the number of accepted draws
per cell is (accepted low parts of that row) x (accepted high parts of that column). The
test spies on the regions and rejection thresholds `_accept_sample` hands to `_cells` while
building real point clouds, and counts, exhaustively over all 2^16 low parts and all 2^15
high parts, how many accepted draws land on each row and each column: every row and every
column of every sampled region must get exactly the same count. Thresholds computed from the
wrong side (e.g. height and width swapped) leave some rows or columns one draw ahead.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

import motskit.models.pointtrack.pointcloud as pcmod
from motskit.models.pointtrack.config import PointCloudConfig


def _frame():
    # boxes chosen so that 2^16 mod h != 2^16 mod w and 2^15 mod h != 2^15 mod w for the tight
    # and the grown boxes (rectangles: the tight box is the rectangle; acceptance ~ 1)
    H, W = 200, 400
    boxes = [(10, 20, 47, 111), (60, 150, 180, 195), (5, 250, 26, 390)]  # (y0, x0, y1, x1)
    m = np.zeros((len(boxes), H, W), bool)
    for i, (y0, x0, y1, x1) in enumerate(boxes):
        m[i, y0:y1, x0:x1] = True
    img = np.random.default_rng(0).integers(0, 256, (H, W, 3), dtype=np.uint8)
    return torch.from_numpy(img), torch.from_numpy(m), torch.tensor([1, 2, 1])


def _counts(h, w, th, tw, c):
    """Accepted draws per row (over all low parts, high part fixed at an accepted value) and per
    column (over all high parts, low part fixed at an accepted value), from the real `_cells`."""
    lo = torch.arange(1 << 16, dtype=torch.int32)
    hi = torch.arange(1 << 15, dtype=torch.int32)
    t = lambda v: torch.tensor([[v]], dtype=torch.int32)  # noqa: E731
    args = (t(h), t(w), t(th), t(tw), c)
    # 0x7FFF as the high part: (2^15 - 1) * w mod 2^15 = 2^15 - w >= any threshold < w, h here;
    # likewise 0xFFFF as the low part
    row, _, ok = pcmod._cells((lo | (0x7FFF << 16)).view(1, -1).clone(), *args)
    per_row = torch.bincount(row.view(-1)[ok.view(-1).bool()], minlength=h)
    _, col, ok = pcmod._cells((0xFFFF | (hi << 16)).view(1, -1).clone(), *args)
    per_col = torch.bincount(col.view(-1)[ok.view(-1).bool()], minlength=w)
    return per_row, per_col


def test_every_cell_of_each_sampled_region_equally_likely(monkeypatch):
    seen = []
    real = pcmod._cells

    def spy(r, h, w, th, tw, c):
        seen.append(torch.cat([h, w, th, tw], 1).clone())
        return real(r, h, w, th, tw, c)

    monkeypatch.setattr(pcmod, "_cells", spy)
    img, masks, cls = _frame()
    pcmod.build_point_clouds(img, masks, cls, PointCloudConfig(n_fg=64, n_env=32), torch.Generator().manual_seed(0))
    assert seen, "the acceptance sampler was not used"
    regions = torch.unique(torch.cat(seen), dim=0).tolist()
    sizes = {(h, w) for h, w, _, _ in regions}
    assert {(37, 91), (120, 45), (21, 140)} <= sizes  # the tight boxes were among them
    c = pcmod._int32_constants(torch.device("cpu"))
    for h, w, th, tw in regions:
        per_row, per_col = _counts(h, w, th, tw, c)
        assert len(per_row) == h and len(per_col) == w
        assert per_row.min() == per_row.max() == (1 << 16) // h, (h, w, th, tw, per_row.unique().tolist())
        assert per_col.min() == per_col.max() == (1 << 15) // w, (h, w, th, tw, per_col.unique().tolist())


@pytest.mark.parametrize("h,w", [(1, 1), (3, 7), (255, 2), (1000, 4097), (1 << 15, 1 << 15)])
def test_cells_exactly_uniform_with_its_documented_thresholds(h, w):
    c = pcmod._int32_constants(torch.device("cpu"))
    per_row, per_col = _counts(h, w, (1 << 16) % h, (1 << 15) % w, c)
    assert per_row.min() == per_row.max() == (1 << 16) // h
    assert per_col.min() == per_col.max() == (1 << 15) // w
