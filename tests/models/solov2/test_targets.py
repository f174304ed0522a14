"""Target assignment on hand-worked inputs (a single square object on a 64x64 image)."""

import torch

from motskit.models.solov2.targets import build_targets, centre_cells, downsample_masks


def square(y0, y1, x0, x1, size=64):
    m = torch.zeros((size, size), dtype=torch.bool)
    m[y0:y1, x0:x1] = True
    return m


def test_single_square_cells_per_level():
    # 16x16 square at rows/cols 8..23: sqrt(wh) = 16, centre of mass (15.5, 15.5).
    m = square(8, 24, 8, 24)[None]
    # Levels: S=4 range (1,16) -> in (inclusive upper), S=8 range (16,32) -> in (inclusive lower),
    # S=8 range (17,64) -> out.
    t = build_targets(m, torch.tensor([1]), grids=(4, 8, 8), scale_ranges=((1, 16), (16, 32), (17, 64)),
                      num_classes=2, sigma=0.2)
    # S=4 (16 px cells): centre cell (0, 0); region 15.5 +- 1.6 -> cells 0..1 -> 2x2 block.
    assert t[0].pos.tolist() == [0, 1, 4, 5]
    cate = torch.full((4, 4), 2)
    cate[0:2, 0:2] = 1
    assert torch.equal(t[0].cate, cate)
    # S=8 (8 px cells): centre cell (1, 1); 13.9 -> 1, 17.1 -> 2 -> rows/cols 1..2.
    assert t[1].pos.tolist() == [9, 10, 17, 18]
    assert int((t[1].cate == 1).sum()) == 4 and int((t[1].cate == 2).sum()) == 60
    assert len(t[2].pos) == 0 and bool((t[2].cate == 2).all())
    # Mask target: the square at 1/4 is rows/cols 2..5 of a 16x16 map, same for every positive.
    expect = torch.zeros((16, 16))
    expect[2:6, 2:6] = 1
    assert t[0].masks.shape == (4, 16, 16)
    assert all(torch.equal(mk, expect) for mk in t[0].masks)


def test_centre_region_clipped_to_3x3():
    # 48x48 square at the top-left, centre 23.5; S=16 (4 px cells): centre cell 5. With
    # sigma=1 the region spans 23.5 +- 24 -> cells 0..11, clipped to 4..6: 9 cells.
    m = square(0, 48, 0, 48)[None]
    t = build_targets(m, torch.tensor([0]), grids=(16,), scale_ranges=((1, 100),), num_classes=2, sigma=1.0)
    expect = sorted(r * 16 + c for r in range(4, 7) for c in range(4, 7))
    assert t[0].pos.tolist() == expect
    assert centre_cells(23.5, 23.5, 24, 24, 64, 64, 16) == (4, 6, 4, 6)


def test_centre_of_mass_not_box_centre():
    # An L shape: box 0..31 x 0..31, but most mass in the left column band.
    m = torch.zeros((64, 64), dtype=torch.bool)
    m[0:32, 0:4] = True
    m[28:32, 0:32] = True
    com_x = float((m.sum(0).double() @ torch.arange(64).double()) / m.sum())
    t = build_targets(m[None], torch.tensor([0]), grids=(16,), scale_ranges=((1, 100),), num_classes=2,
                      sigma=0.0)
    # sigma 0: only the centre cell, at the centre of mass (not at the box centre 15.5 -> col 3).
    col = int(com_x / 64 * 16)
    row = int(float((m.sum(1).double() @ torch.arange(64).double()) / m.sum()) / 64 * 16)
    assert col != 3
    assert t[0].pos.tolist() == [row * 16 + col]


def test_smaller_object_wins_shared_cell_and_labels():
    big = square(0, 40, 0, 40)
    small = square(16, 24, 16, 24)  # centre of mass 19.5, the big one's too: S=4 cell (1, 1)
    t = build_targets(torch.stack([small, big]), torch.tensor([1, 0]), grids=(4,), scale_ranges=((1, 64),),
                      num_classes=2, sigma=0.0)
    assert t[0].pos.tolist() == [5]
    assert int(t[0].cate.reshape(-1)[5]) == 1  # the small (label 1) object's
    assert torch.equal(t[0].masks[0], downsample_masks(small[None], 4)[0])


def test_empty_and_vanishing_objects_skipped():
    m = torch.zeros((3, 32, 32), dtype=torch.bool)
    m[1, 0, 0] = True       # one pixel: empty at 1/4
    m[2, 8:16, 8:16] = True
    t = build_targets(m, torch.tensor([0, 0, 1]), grids=(2,), scale_ranges=((1, 64),), num_classes=2)
    assert len(t[0].pos) == 1 and int(t[0].cate.reshape(-1)[t[0].pos[0]]) == 1
    t0 = build_targets(torch.zeros((0, 32, 32), dtype=torch.bool), torch.zeros(0, dtype=torch.int64),
                       grids=(2, 3), scale_ranges=((1, 8), (4, 64)), num_classes=2)
    assert [len(x.pos) for x in t0] == [0, 0] and t0[1].masks.shape == (0, 8, 8)
