"""Batched point clouds of all instances of a frame, in one pass on the given device.

For each object (spec §1, with §7's changes): the tight mask box grown by int(0.2 h) rows
and int(0.2 w) columns per side and clipped to the image; `n_fg` foreground points drawn
with replacement from the mask pixels and `n_env` environment points from the grown box
minus the mask; features

    foreground  (N, n_fg, 5):  B, G, R (/255), dv, du (offset to the centre of mass, /128)
    environment (N, n_env, 8): B, G, R, dv, du, 3-d fixed category code of the pixel
    box code    (N, 64):       sin/cos of the scaled (cx, cy, w+1, h+1) of the tight box

Colour order is BGR (what OpenCV reads, as PointTrack). An object without environment
pixels gets all-zero environment features (as PointTrack); an empty mask all zeros.

Sampling (`_accept_sample`): candidates uniform in the object's tight box (foreground) or
grown box (environment), read from the mask at those pixels, the first n accepted kept.
Accepted candidates are i.i.d. uniform over the mask (resp. box minus mask) pixels, the
distribution of sampling with replacement from the pixel lists; objects whose acceptance
rate is tiny are sampled exactly from their pixel list instead. No full-frame pass per
object: counts and centres of mass come from reductions over the tight box only, boxes from
the caller (e.g. the RLEs) or from one pass over all masks, environment categories from
the other masks at the sampled pixels. Samples are returned as flat pixel positions
(`fg_pix`, `env_pix`: y * W + x) and can be injected back; ranks into the row-major pixel
lists (`fg_idx`, `env_idx`, as the numpy reference takes them) can be injected too, which
samples nothing (`sample_ranks`) and is how the tests compare object by object.

Masks are (M, H, W) bool tensors or `RLEMasks` (the frame's RLEs, read without decoding:
the same seed gives the same points either way).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from motskit.data.classes import IGNORE
from motskit.models.pointtrack.config import (
    CATEGORY_CODES,
    KITTI_SIZE,
    LABEL_BACKGROUND,
    LABEL_IGNORE,
    LABEL_OTHER_CLASS,
    LABEL_SAME_CLASS,
    PointCloudConfig,
)


@dataclass
class PointClouds:
    """Features of K objects plus what produced them (samples, counts, boxes, centres)."""

    fg: torch.Tensor  # (K, n_fg, 5) float32
    env: torch.Tensor  # (K, n_env, 8) float32
    box: torch.Tensor  # (K, box_dim) float32
    fg_idx: torch.Tensor  # (K, n_fg) int64 ranks into the mask pixel list (-1: not known)
    env_idx: torch.Tensor  # (K, n_env) int64 ranks into the environment pixel list (-1: not known)
    fg_count: torch.Tensor  # (K,) mask pixels
    env_count: torch.Tensor  # (K,) environment pixels
    boxes: torch.Tensor  # (K, 4) tight boxes (x0, y0, x1, y1), exclusive upper bound
    centres: torch.Tensor  # (K, 2) centre of mass (row, col), float64
    fg_pix: torch.Tensor  # (K, n_fg) int64 flat pixel positions y * W + x of the points
    env_pix: torch.Tensor  # (K, n_env) int64

    def __len__(self) -> int:
        return self.fg.shape[0]

    def to(self, device) -> "PointClouds":
        return PointClouds(*(getattr(self, f).to(device) for f in self.__dataclass_fields__))

    @staticmethod
    def cat(parts: list["PointClouds"]) -> "PointClouds":
        return PointClouds(*(torch.cat([getattr(p, f) for p in parts]) for f in PointClouds.__dataclass_fields__))


def sample_ranks(counts: torch.Tensor, n: int, generator: torch.Generator | None = None) -> torch.Tensor:
    """(K,) segment sizes -> (K, n) uniform ranks in [0, count) with replacement (0 where
    the segment is empty). float64 uniforms keep the ranks exact for any mask size."""
    counts = counts.to(torch.int64)
    u = torch.rand((counts.shape[0], n), generator=generator, dtype=torch.float64, device=counts.device)
    r = (u * counts[:, None].to(torch.float64)).floor().to(torch.int64)
    return torch.minimum(r, (counts[:, None] - 1).clamp(min=0))


def box_code(boxes: torch.Tensor, image_size: tuple[int, int], cfg: PointCloudConfig) -> torch.Tensor:
    """(K, 4) exclusive boxes -> (K, 4 * freqs * 2) sin/cos position code (spec §1).
    image_size: (h, w), or a (K, 2) tensor of per-box sizes.

    Normalised by the image size (or PointTrack's fixed 1242x375 with box_norm='kitti'),
    then (cx, cy, w + 1, h + 1) (the +1 after normalising is PointTrack's), x100, times
    1/1000^(k/freqs); the first half is sin, the second cos, value-major."""
    if cfg.box_norm == "kitti":
        image_size = KITTI_SIZE
    if isinstance(image_size, torch.Tensor) and image_size.dim() == 2:  # per-row (h, w)
        hw = image_size.to(device=boxes.device, dtype=torch.float32)
        div = torch.stack([hw[:, 1], hw[:, 0], hw[:, 1], hw[:, 0]], 1)
    else:
        h, w = (int(v) for v in image_size)
        div = torch.tensor([w, h, w, h], dtype=torch.float32, device=boxes.device)
    b = boxes.to(torch.float32) / div
    v = torch.stack([(b[:, 0] + b[:, 2]) / 2, (b[:, 1] + b[:, 3]) / 2,
                     b[:, 2] - b[:, 0] + 1, b[:, 3] - b[:, 1] + 1], dim=1) * 100.0
    k = torch.arange(cfg.box_freqs, dtype=torch.float32, device=boxes.device)
    freq = 1.0 / (1000.0 ** (k / cfg.box_freqs))
    a = (v[:, :, None] * freq[None, None, :]).reshape(len(b), -1)
    return torch.cat([torch.sin(a), torch.cos(a)], dim=1)


class _Bitmaps:
    """(M, H, W) bool masks as the point cloud builder reads them."""

    def __init__(self, masks: torch.Tensor):
        self.u8 = masks.view(torch.uint8) if masks.dtype == torch.bool else (masks != 0).view(torch.uint8)
        self.shape, self.device = tuple(masks.shape), masks.device

    def lookup(self, j: torch.Tensor, pix: torch.Tensor) -> torch.Tensor:
        """Mask j[r]'s values (uint8 0/1) at flat pixel positions pix[r] -> pix.shape."""
        hw = self.shape[1] * self.shape[2]
        return self.u8.reshape(-1).index_select(0, (pix + (j * hw)[:, None]).reshape(-1)).view(pix.shape)

    def boxes(self) -> torch.Tensor:
        return mask_boxes(self.u8)

    def box_stats(self, geo):
        return _box_stats(self.u8, geo, self.device)

    def region(self, j: int, a: int, b: int, c: int, d: int) -> torch.Tensor:
        return self.u8[j, a:b, c:d]


class RLEMasks:
    """(M, H, W) masks as COCO run-length encodings, read by `build_point_clouds` without
    decoding them: a pixel's value is the parity of the number of run ends up to its
    column-major position (one search in the sorted run ends of all masks), and counts and
    centres of mass come from closed-form sums over the runs of ones."""

    def __init__(self, rles: list[dict], size: tuple[int, int], device="cpu"):
        from motskit.data.rle_check import rle_runs

        H, W = (int(v) for v in size)
        self.shape, self.device = (len(rles), H, W), torch.device(device)
        if any(not isinstance(r["counts"], (str, bytes)) for r in rles):  # uncompressed counts lists
            from pycocotools import mask as mask_utils

            rles = [r if isinstance(r["counts"], (str, bytes)) else mask_utils.frPyObjects(r, H, W) for r in rles]
        self.rles = rles
        runs, si = rle_runs([r["counts"] for r in rles])
        m, hw = len(rles), H * W
        first = np.searchsorted(si, np.arange(m + 1))  # run index where each mask starts
        ends = np.cumsum(runs)
        ends = ends - np.concatenate([[0], ends])[first[:-1]][si]  # per-mask run ends (column-major)
        if m and (np.bincount(si, weights=runs, minlength=m) != hw).any():
            raise ValueError(f"RLE runs do not cover {H}x{W}")
        t = lambda a: torch.from_numpy(np.ascontiguousarray(a, dtype=np.int64)).to(self.device)  # noqa: E731
        self.ends = t(ends + si * hw)  # sorted over all masks
        self.first = t(first)
        self.local_ends, self.run_mask, self.runs = t(ends), t(si), t(runs)
        self.run_index = t(np.arange(len(runs)) - first[:-1][si] if len(runs) else np.zeros(0))

    def lookup(self, j: torch.Tensor, pix: torch.Tensor) -> torch.Tensor:
        _, H, W = self.shape
        y = torch.div(pix, W, rounding_mode="floor")
        q = (pix - y * W) * H + y + (j * (H * W))[:, None]  # column-major position in the stack
        r = torch.searchsorted(self.ends, q, right=True) - self.first[j][:, None]
        return (r & 1).to(torch.uint8)

    def boxes(self) -> torch.Tensor:
        from motskit.data.masks import rle_boxes

        return torch.from_numpy(rle_boxes(self.rles).astype(np.int64)).to(self.device)

    def box_stats(self, geo):
        """Counts and centres of the masks geo[:, 0] from the runs of ones: the sums of rows
        and columns below a column-major position p = a H + b are F(p) = a H (H-1) / 2 +
        b (b-1) / 2 and G(p) = H a (a-1) / 2 + a b."""
        _, H, _ = self.shape
        k = len(geo)
        dev = self.device
        sel = torch.tensor([g[0] for g in geo], dtype=torch.int64, device=dev)
        ones = (self.run_index & 1) == 1
        e = self.local_ends[ones]
        s = e - self.runs[ones]
        owner = self.run_mask[ones]

        def fg(p):
            a, b = torch.div(p, H, rounding_mode="floor"), p % H
            return a * (H * (H - 1) // 2) + b * (b - 1) // 2, H * a * (a - 1) // 2 + a * b

        fe, ge = fg(e)
        fs, gs = fg(s)
        m = self.shape[0]
        z = torch.zeros(m, dtype=torch.int64, device=dev)
        cnt = z.index_add(0, owner, e - s)[sel]
        sy = z.index_add(0, owner, fe - fs)[sel]
        sx = z.index_add(0, owner, ge - gs)[sel]
        n = cnt.clamp(min=1).to(torch.float64)
        if not k:
            return cnt, n[:0], n[:0]
        return cnt, sy.to(torch.float64) / n, sx.to(torch.float64) / n

    def region(self, j: int, a: int, b: int, c: int, d: int) -> torch.Tensor:
        W = self.shape[2]
        yy, xx = torch.meshgrid(torch.arange(a, b, device=self.device), torch.arange(c, d, device=self.device),
                                indexing="ij")
        pix = (yy * W + xx).reshape(1, -1)
        return self.lookup(torch.tensor([j], device=self.device), pix).view(b - a, d - c)


def build_point_clouds(
    image: torch.Tensor,
    masks,
    classes: torch.Tensor,
    cfg: PointCloudConfig,
    generator: torch.Generator | None = None,
    select: torch.Tensor | None = None,
    fg_idx: torch.Tensor | None = None,
    env_idx: torch.Tensor | None = None,
    train: bool = False,
    boxes: torch.Tensor | None = None,
    fg_pix: torch.Tensor | None = None,
    env_pix: torch.Tensor | None = None,
) -> PointClouds:
    """Point clouds of objects `select` (default: all) of one frame.

    image: (H, W, 3) uint8 or float (0..255) BGR, on the device. masks: (M, H, W) bool (or
    an RLEMasks), all instances of the frame (they define the environment labels). classes: (M,) KITTI MOTS
    class ids. generator: seeds the sampling (and the training jitter). boxes: (M, 4) tight
    boxes (x0, y0, x1, y1), exclusive, of all masks if known (e.g. from the RLEs; saves the
    pass over the masks). Injected samples instead of sampling: fg_pix / env_pix (K, n) flat
    pixel positions y * W + x (checked to lie on the mask / environment), or fg_idx /
    env_idx (K, n) ranks into the pixel lists (the other one is drawn by `sample_ranks`).
    """
    dev = masks.device
    if len(masks.shape) != 3 or tuple(image.shape[:2]) != tuple(masks.shape[1:]) or image.dim() != 3 or image.shape[2] != 3:
        raise ValueError(f"image {tuple(image.shape)} and masks {tuple(masks.shape)} must be (H, W, 3) and (M, H, W)")
    m_all, H, W = masks.shape
    classes = torch.as_tensor(classes, device=dev).to(torch.int64).reshape(-1)
    if len(classes) != m_all:
        raise ValueError(f"{len(classes)} classes for {m_all} masks")
    sel = torch.arange(m_all, device=dev) if select is None else torch.as_tensor(select, device=dev).to(torch.int64)
    k = len(sel)
    src = masks if isinstance(masks, RLEMasks) else _Bitmaps(masks)

    # tight boxes of all M masks: given (e.g. from the RLEs), or from one pass over the masks
    boxes = src.boxes() if boxes is None else torch.as_tensor(boxes, device=dev).to(torch.int64).reshape(m_all, 4)
    # box geometry of the K objects on the host (a few dozen numbers: numpy's per-op cost
    # is a fraction of torch's), moved to the device in one piece
    sel_np = sel.cpu().numpy()
    tb = boxes[sel].cpu().numpy()
    ne = (tb[:, 2] > tb[:, 0]) & (tb[:, 3] > tb[:, 1])
    x0 = np.where(ne, tb[:, 0], 0); y0 = np.where(ne, tb[:, 1], 0)
    x1 = np.where(ne, tb[:, 2] - 1, 0); y1 = np.where(ne, tb[:, 3] - 1, 0)  # inclusive
    bh = (y1 - y0 + 1) * ne
    bw = x1 - x0 + 1
    gy = np.floor(cfg.grow * bh.astype(np.float64)).astype(np.int64)
    gx = np.floor(cfg.grow * bw.astype(np.float64)).astype(np.int64)
    cy0 = np.maximum(y0 - gy, 0); cy1 = np.minimum(y1 + gy, H - 1)
    cx0 = np.maximum(x0 - gx, 0); cx1 = np.minimum(x1 + gx, W - 1)
    ch = (cy1 - cy0 + 1) * ne
    cw = cx1 - cx0 + 1
    # mask pixels and centre of mass from row / column sums over the tight boxes only
    geo = np.stack([sel_np, y0, y0 + bh, x0, x1 + 1], 1).tolist()
    # environment categories: the other masks whose boxes meet the object's crop
    mbn = boxes.cpu().numpy()
    meet = ((mbn[None, :, 0] <= cx1[:, None]) & (mbn[None, :, 2] > cx0[:, None])
            & (mbn[None, :, 1] <= cy1[:, None]) & (mbn[None, :, 3] > cy0[:, None]) & ne[:, None])  # (K, M)
    meet[np.arange(k), sel_np] = False
    pk_np, pj_np = np.nonzero(meet)
    gt = torch.from_numpy(np.stack([x0, y0, x1, y1, bh, bw, cy0, cy1, cx0, cx1, ch, cw, ne,
                                    x0 * ne, y0 * ne, (x1 + 1) * ne, (y1 + 1) * ne]).astype(np.int64)).to(dev)
    x0, y0, x1, y1, bh, bw, cy0, cy1, cx0, cx1, ch, cw, nonempty = gt[:13].unbind(0)
    tight = gt[13:].t().contiguous()  # (K, 4) tight boxes, zeros for empty masks
    nonempty = nonempty.bool()

    fg_count, cy, cx = src.box_stats(geo)
    env_count = ch * cw - fg_count
    injected_ranks = fg_idx is not None or env_idx is not None
    if injected_ranks:
        if not isinstance(src, _Bitmaps):
            raise ValueError("injected ranks need bitmap masks (inject pixel positions with RLE masks)")
        fpix, epix, fg_idx, env_idx = _rank_pixels(src.u8, sel, cy0, cx0, ch, cw, nonempty, W, cfg, generator,
                                                   fg_idx, env_idx)
    elif fg_pix is not None or env_pix is not None:
        if fg_pix is None or env_pix is None:
            raise ValueError("inject both fg_pix and env_pix")
        fpix = torch.as_tensor(fg_pix, device=dev).to(torch.int64)
        epix = torch.as_tensor(env_pix, device=dev).to(torch.int64)
        _check_pixels(src, sel, fpix, epix, (k, cfg.n_fg), (k, cfg.n_env), fg_count, env_count,
                      cy0, cy1, cx0, cx1, W)
    else:
        regions = torch.cat([torch.stack([y0, x0, bh, bw], 1), torch.stack([cy0, cx0, ch, cw], 1)])
        fpix, epix = _accept_sample(src, sel, regions, fg_count, env_count, cfg.n_fg, cfg.n_env, generator)
    if not injected_ranks:
        fg_idx = torch.full((k, cfg.n_fg), -1, dtype=torch.int64, device=dev)
        env_idx = torch.full((k, cfg.n_env), -1, dtype=torch.int64, device=dev)

    # features of all points in one gather; offsets to the centre of mass (pixel positions
    # are exact in float32 below 2^24 = 16.7 M pixels; larger images take float64)
    nf = cfg.n_fg
    pix = torch.cat([fpix, epix], 1)
    col = image.reshape(H * W, 3).index_select(0, pix.reshape(-1)).view(k, -1, 3).to(torch.float32).div_(255.0)
    ft = torch.float32 if H * W < 2 ** 24 else torch.float64
    pf = pix.to(ft)
    py = (pf / W).floor_()
    px = pf - py * W
    dy = ((py - cy.to(ft)[:, None]) / cfg.offset_scale).to(torch.float32)[..., None]
    dx = ((px - cx.to(ft)[:, None]) / cfg.offset_scale).to(torch.float32)[..., None]

    # environment category codes: look the sampled pixels up in the other masks whose
    # boxes meet the object's crop; priority same class > other class > ignore > background
    pk, pj = (torch.from_numpy(a.astype(np.int64)).to(dev) for a in (pk_np, pj_np))
    own = classes[sel]
    if cfg.class_aware:
        prio = torch.where(classes[pj] == own[pk], 3, torch.where(classes[pj] == IGNORE, 1, 2))
    else:
        prio = torch.where(classes[pj] == own[pk], 3, 0)
    best = torch.zeros((k, cfg.n_env), dtype=torch.uint8, device=dev)  # (K, n_env) best priority
    if len(pk):
        hit = src.lookup(pj, epix.index_select(0, pk))
        best.scatter_reduce_(0, pk[:, None].expand_as(hit), hit * prio.to(torch.uint8)[:, None], "amax")
    table = torch.tensor([CATEGORY_CODES[c] for c in (LABEL_BACKGROUND, LABEL_IGNORE, LABEL_OTHER_CLASS,
                                                      LABEL_SAME_CLASS)], dtype=torch.float32, device=dev)
    code = table.index_select(0, best.reshape(-1).to(torch.int64)).view(k, -1, 3)
    fg_feat = torch.cat([col[:, :nf], dy[:, :nf], dx[:, :nf]], 2)
    env_feat = torch.cat([col[:, nf:], dy[:, nf:], dx[:, nf:], code], 2)
    # objects without mask / environment pixels: all-zero features (as PointTrack)
    zero_fg, zero_env = fg_count == 0, env_count <= 0
    if bool(zero_fg.any()):
        fg_feat[zero_fg] = 0
    if bool(zero_env.any()):
        env_feat[zero_env] = 0

    if train and cfg.shift_sigma > 0:
        fg_feat[..., 3:5] += torch.randn(fg_feat[..., 3:5].shape, generator=generator, device=dev) * cfg.shift_sigma
        env_feat[..., 3:5] += torch.randn(env_feat[..., 3:5].shape, generator=generator, device=dev) * cfg.shift_sigma

    bcode = box_code(tight, (H, W), cfg) * nonempty[:, None]
    return PointClouds(fg_feat, env_feat, bcode, fg_idx, env_idx, fg_count, env_count, tight,
                       torch.stack([cy, cx], dim=1), fpix, epix)


def _box_stats(u8, geo, dev):
    """Mask pixels and centre of mass (row, col; float64, exact sums) of objects given as
    [mask index, row0, row1, col0, col1] (exclusive) lists: two reductions per object over
    its tight box (nothing outside it is read)."""
    k = len(geo)
    if not k:
        z = torch.zeros(0, dtype=torch.int64, device=dev)
        return z, z.to(torch.float64), z.to(torch.float64)
    rows, cols = [], []
    # row / column sums are at most W / H: int16 is exact (and about twice as fast) below 2^15
    acc = torch.int16 if max(u8.shape[1], u8.shape[2]) < 2 ** 15 else torch.int32
    for j, a, b, c, d in geo:
        v = u8[j, a:b, c:d]
        rows.append(v.sum(1, dtype=acc))
        cols.append(v.sum(0, dtype=acc))
    g = np.asarray(geo, dtype=np.int64).reshape(k, 5)
    # segment ids and absolute row / column of every row / column sum, built on the host
    nr, nc = g[:, 2] - g[:, 1], g[:, 4] - g[:, 3]
    seg_r, seg_c = np.repeat(np.arange(k), nr), np.repeat(np.arange(k), nc)
    r_abs = np.arange(nr.sum()) - np.repeat(np.cumsum(nr) - nr - g[:, 1], nr)
    c_abs = np.arange(nc.sum()) - np.repeat(np.cumsum(nc) - nc - g[:, 3], nc)
    seg_r, seg_c, r_abs, c_abs = (torch.from_numpy(x).to(dev) for x in (seg_r, seg_c, r_abs, c_abs))
    rv, cv = torch.cat(rows).to(torch.int64), torch.cat(cols).to(torch.int64)
    z = torch.zeros(k, dtype=torch.int64, device=dev)
    cnt = z.index_add(0, seg_r, rv)
    sy = z.index_add(0, seg_r, rv * r_abs)
    sx = z.index_add(0, seg_c, cv * c_abs)
    n = cnt.clamp(min=1).to(torch.float64)
    return cnt, sy.to(torch.float64) / n, sx.to(torch.float64) / n


# acceptance sampling: objects whose acceptance rate is below this are sampled exactly
_EXACT_BELOW = 1 / 32


def _accept_sample(src, sel, regions, fg_count, env_count, n_fg, n_env, generator):
    """Uniform samples with replacement of the mask pixels in each object's tight box and of
    the non-mask pixels in its grown box -> flat pixel positions (K, n_fg), (K, n_env).

    regions: (2K, 4) (row0, col0, h, w): K tight boxes, then K grown boxes. Candidates are
    drawn uniformly in a region (one float64 uniform each: the row from u * h, the column
    from the fraction); the first n whose mask value is the wanted one (1 in the tight box,
    0 in the grown box) are kept, in rounds until every object has its n. Objects whose
    acceptance rate is below 1/32 are drawn from their exact pixel list; objects with no
    such pixel get their region's first pixel (their features are zeroed)."""
    k = len(sel)
    fg = _accept_block(src, sel, regions[:k], fg_count, n_fg, 1, generator)
    env = _accept_block(src, sel, regions[k:], env_count, n_env, 0, generator)
    return fg, env


def _accept_block(src, sel, regions, good, n, want, generator):
    dev = src.device
    k = len(sel)
    W = src.shape[2]
    # per-object bookkeeping (K numbers) on the host; the candidates on the device
    rg, gd = regions.cpu().numpy(), good.cpu().numpy()
    r0, c0, h, w = rg.T
    base_np = r0 * W + c0
    p = gd.astype(np.float64) / np.maximum(h * w, 1).astype(np.float64)
    exact = (gd > 0) & (p < _EXACT_BELOW)
    filled = ((gd == 0) * n + exact * n).astype(np.int64)  # done from the start: empty or exact
    base = torch.from_numpy(base_np.astype(np.int64)).to(dev)
    hf, wf, basef = torch.from_numpy(np.stack([h, w, base_np]).astype(np.float64)).to(dev).unbind(0)
    out = base[:, None].repeat(1, n + 1)  # column n: where rejected candidates go
    flip = 1 - want  # accepted = mask value XOR flip
    while True:
        todo_np = np.flatnonzero(filled < n)
        if len(todo_np) == 0:
            break
        every = len(todo_np) == k
        todo = torch.from_numpy(todo_np.astype(np.int64)).to(dev)
        ix = slice(None) if every else todo
        # candidates: the neediest object's expectation plus ~4 sigma of its accepted
        # count (a second round is rare), capped at 2.5 n
        rem, pt = (n - filled[todo_np]).astype(np.float64), p[todo_np]
        m = int(min(float(((rem + 4 * np.sqrt(rem * (1 - pt)) + 4) / pt).max()), 2.5 * n + 64))
        q = torch.rand((len(todo_np), m), generator=generator, dtype=torch.float64, device=dev).mul_(hf[ix, None])
        row = q.floor()
        col = q.sub_(row).mul_(wf[ix, None]).floor_()  # the fraction is uniform too: the column
        cand = col.add_(row, alpha=W).add_(basef[ix, None]).to(torch.int64)  # exact below 2^53
        val = src.lookup(sel[ix], cand)
        pos = torch.cumsum(val ^ flip if flip else val, 1, dtype=torch.int64)  # accepted so far
        ft = torch.from_numpy(filled[todo_np]).to(dev)
        done = (pos[:, -1] + ft).clamp(max=n)
        # slot of each candidate: its accepted rank, or column n (rejected, or beyond n)
        rej = val ^ want if want else val  # uint8 0/1
        slot = pos.add_(ft[:, None] - 1).add_(rej, alpha=2 * n + 2).clamp_(max=n)
        if every:
            out.scatter_(1, slot, cand)
        else:
            sub = out[todo]
            sub.scatter_(1, slot, cand)
            out[todo] = sub
        filled[todo_np] = done.cpu().numpy()
    for s in np.flatnonzero(exact).tolist():  # rare: thin masks in big boxes, exact lists
        a, b, hh, ww = (int(v) for v in rg[s])
        pl = (src.region(int(sel[s]), a, a + hh, b, b + ww).reshape(-1) == want).nonzero().reshape(-1)
        r = sample_ranks(torch.tensor([len(pl)], device=dev), n, generator)[0]
        loc = pl[r]
        out[s, :n] = base[s] + torch.div(loc, ww, rounding_mode="floor") * W + loc % ww
    return out[:, :n]


def _rank_pixels(u8, sel, cy0, cx0, ch, cw, nonempty, W, cfg, generator, fg_idx, env_idx):
    """Injected ranks into the row-major pixel lists -> flat pixel positions (the exact
    path: the objects' crops are copied into one ragged buffer and their pixel lists found)."""
    area = ch * cw
    seg_end = torch.cumsum(area, 0)
    seg_start = seg_end - area
    buf = u8.new_empty(int(seg_end[-1]) if len(sel) else 0)
    for j, a, b, c, d, o, ok in torch.stack([sel, cy0, cy0 + ch, cx0, cx0 + cw, seg_start, nonempty], 1).tolist():
        if ok:
            buf[o:o + (b - a) * (d - c)].view(b - a, d - c).copy_(u8[j, a:b, c:d])
    sp = _sample_segments(buf, seg_start, area, ch, cw.clamp(min=1), cfg, generator, fg_idx, env_idx)
    fy, fx = _rowcol(sp["fp"], sp["fg_count"], seg_start, cw.clamp(min=1), cy0, cx0)
    ey, ex = _rowcol(sp["ep"], sp["env_count"], seg_start, cw.clamp(min=1), cy0, cx0)
    return fy * W + fx, ey * W + ex, sp["fg_idx"], sp["env_idx"]


def _check_pixels(src, sel, fpix, epix, fshape, eshape, fg_count, env_count, cy0, cy1, cx0, cx1, W):
    if tuple(fpix.shape) != fshape or tuple(epix.shape) != eshape:
        raise ValueError(f"injected pixels {tuple(fpix.shape)}, {tuple(epix.shape)} != {fshape}, {eshape}")
    hw = src.shape[1] * src.shape[2]
    if (fpix < 0).any() or (fpix >= hw).any() or (epix < 0).any() or (epix >= hw).any():
        raise ValueError("injected pixels outside the image")
    on = src.lookup(sel, fpix) == 1
    ey, ex = torch.div(epix, W, rounding_mode="floor"), epix % W
    inside = (ey >= cy0[:, None]) & (ey <= cy1[:, None]) & (ex >= cx0[:, None]) & (ex <= cx1[:, None])
    off = (src.lookup(sel, epix) == 0) & inside
    if not (on | (fg_count == 0)[:, None]).all() or not (off | (env_count == 0)[:, None]).all():
        raise ValueError("injected pixels not on the objects' masks / environments")


def _sample_segments(buf, seg_start, area, ch, cw, cfg, generator, fg_idx=None, env_idx=None) -> dict:
    """The sampling core on a ragged buffer of K row-major crops (1 = the object's mask):
    counts, centres of mass within the crops, ranks and the flat buffer positions of the
    sampled foreground (fp) and environment (ep) points."""
    dev = buf.device
    k = len(seg_start)
    seg_end = seg_start + area
    fg_pos = buf.nonzero().reshape(-1)  # sorted flat buffer positions of all mask pixels
    fg_off = torch.searchsorted(fg_pos, seg_start)
    fg_count = torch.searchsorted(fg_pos, seg_end) - fg_off
    env_count = area - fg_count
    env_ord0 = seg_start - fg_off  # environment pixels before each segment

    # centre of mass (row, col), exact integer sums without per-pixel work: mask pixels per
    # crop row from searches of the row boundaries, and the sum of flat positions from a
    # prefix sum (sum of columns = sum of positions - width * sum of rows)
    hc = int(ch.max()) if k else 0
    rb = torch.minimum(seg_start[:, None] + torch.arange(hc + 1, device=dev)[None] * cw[:, None], seg_end[:, None])
    per_row = torch.diff(torch.searchsorted(fg_pos, rb), dim=1)  # (K, hc)
    sum_r = (per_row * torch.arange(hc, device=dev)[None]).sum(1)
    cs = torch.cumsum(fg_pos, 0)
    csn = len(cs)

    def upto(i):  # sum of fg_pos[:i]
        return torch.where(i > 0, cs[(i - 1).clamp(0, max(csn - 1, 0))], 0) if csn else torch.zeros_like(i)

    sum_pos = upto(fg_off + fg_count) - upto(fg_off) - fg_count * seg_start
    sum_c = sum_pos - cw * sum_r
    cnt = fg_count.clamp(min=1).to(torch.float64)
    cy = sum_r.to(torch.float64) / cnt
    cx = sum_c.to(torch.float64) / cnt

    injected = fg_idx is not None or env_idx is not None
    fg_idx = sample_ranks(fg_count, cfg.n_fg, generator) if fg_idx is None else torch.as_tensor(fg_idx, device=dev).to(torch.int64)
    env_idx = sample_ranks(env_count, cfg.n_env, generator) if env_idx is None else torch.as_tensor(env_idx, device=dev).to(torch.int64)
    if injected:
        if fg_idx.shape != (k, cfg.n_fg) or env_idx.shape != (k, cfg.n_env):
            raise ValueError(f"injected ranks {tuple(fg_idx.shape)}, {tuple(env_idx.shape)} != "
                             f"{(k, cfg.n_fg)}, {(k, cfg.n_env)}")
        if (fg_idx >= fg_count[:, None].clamp(min=1)).any() or (env_idx >= env_count[:, None].clamp(min=1)).any() \
                or (fg_idx < 0).any() or (env_idx < 0).any():
            raise ValueError("injected ranks beyond the objects' pixel counts")

    # flat buffer positions of the sampled points. Environment rank q of segment s is the
    # Q-th environment pixel overall (Q = env_ord0[s] + q); it sits at Q + #{i: g_i <= Q}
    # with g_i = fg_pos[i] - i the environment pixels before mask pixel i, so no second
    # nonzero over the crops is needed.
    fp = fg_pos[(fg_off[:, None] + fg_idx).clamp(max=max(len(fg_pos) - 1, 0))] if len(fg_pos) else fg_idx * 0
    q = env_ord0[:, None] + env_idx
    g = fg_pos - torch.arange(len(fg_pos), device=dev)  # non-decreasing
    ep = q + torch.searchsorted(g, q, right=True)
    return dict(fg_count=fg_count, env_count=env_count, fp=fp, ep=ep, fg_idx=fg_idx, env_idx=env_idx, cy=cy, cx=cx)


def mask_boxes(u8: torch.Tensor) -> torch.Tensor:
    """(M, H, W) uint8 0/1 masks -> (M, 4) int64 tight boxes (x0, y0, x1, y1), exclusive;
    zeros for empty masks. One pass over the masks for the occupied rows (read as the widest
    integer words that divide W: a word of 0/1 bytes is > 0 iff a byte is set), then the
    columns from each mask's band of occupied rows only."""
    m, H, W = u8.shape
    dev = u8.device
    u8 = u8.contiguous()
    word = next((d for d, nb in ((torch.int64, 8), (torch.int32, 4), (torch.int16, 2)) if W % nb == 0), None)
    rows = (u8.view(word) if word is not None else u8).amax(2) > 0  # (M, H)
    ar_h = torch.arange(H, device=dev)
    y0 = torch.where(rows, ar_h, H).amin(1)
    y1 = torch.where(rows, ar_h, -1).amax(1) + 1
    band = torch.stack([y0, y1], 1).tolist()
    cols = torch.stack([u8[j, a:b].amax(0) if b > a else u8.new_zeros(W) for j, (a, b) in enumerate(band)]) > 0
    ar_w = torch.arange(W, device=dev)
    out = torch.stack([torch.where(cols, ar_w, W).amin(1), y0, torch.where(cols, ar_w, -1).amax(1) + 1, y1], 1)
    return torch.where((y1 > y0)[:, None], out, 0)


def _rowcol(pos, count, seg_start, cw, cy0, cx0):
    """Flat crop-buffer positions (K, n) -> image rows and columns. Objects with an empty
    pixel list get their crop's first pixel (their features are zeroed)."""
    p = torch.where(count[:, None] > 0, pos - seg_start[:, None], 0)
    r = p // cw[:, None]
    return cy0[:, None] + r, cx0[:, None] + (p - r * cw[:, None])
