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
grown box (environment), read from the mask at those pixels, the first n accepted kept; the
foreground and environment rows of all objects are sampled in one pass. A candidate is one
31-bit integer draw of the generator, mapped to a cell of the box by Lemire's multiply-shift
with rejection (row from 16 bits, column from 15), so every pixel of the box is exactly
equally likely. Accepted candidates are i.i.d. uniform over the mask (resp. box minus mask)
pixels, the distribution of sampling with replacement from the pixel lists; objects whose
acceptance rate is tiny are sampled exactly from their pixel list instead. No full-frame
pass per object: counts and centres of mass come from reductions over the tight box only,
boxes from the caller (e.g. the RLEs) or from one pass over all masks, environment
categories from the other masks at the sampled pixels. Samples are returned as flat pixel
positions (`fg_pix`, `env_pix`: y * W + x) and can be injected back; ranks into the
row-major pixel lists (`fg_idx`, `env_idx`, as the numpy reference takes them) can be
injected too, which samples nothing (`sample_ranks`) and is how the tests compare object by
object. The features of all points are written into one channel-first (K, 8, n) buffer,
the layout the network's 1-d convolutions read; `fg` / `env` are (K, n, C) views of it.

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
    """(M, H, W) bool masks as the point cloud builder reads them (flat uint8 0/1 storage)."""

    def __init__(self, masks: torch.Tensor):
        u8 = masks.view(torch.uint8) if masks.dtype == torch.bool else (masks != 0).view(torch.uint8)
        self.u8 = u8.contiguous()
        self.flat = self.u8.reshape(-1)
        self.shape, self.device = tuple(masks.shape), masks.device

    def lookup(self, j: torch.Tensor, pix: torch.Tensor) -> torch.Tensor:
        """Mask j[r]'s values (uint8 0/1) at flat pixel positions pix[r] -> pix.shape."""
        hw = self.shape[1] * self.shape[2]
        return self.flat.index_select(0, (pix + (j * hw).to(pix.dtype)[:, None]).reshape(-1)).view(pix.shape)

    def lookup_stack(self, q: torch.Tensor, j: np.ndarray, moff: np.ndarray) -> torch.Tensor:
        """Values at positions q in the flat mask stack (q = j * H * W + y * W + x; row r of
        q in mask j[r], which starts at moff[r])."""
        return self.flat.index_select(0, q.reshape(-1)).view(q.shape)

    def boxes(self) -> torch.Tensor:
        return mask_boxes(self.u8)

    def box_stats(self, geo):
        return _box_stats(self.flat, self.shape, geo, self.device)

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
        pix = pix.to(torch.int64)
        y = torch.div(pix, W, rounding_mode="floor")
        q = (pix - y * W) * H + y + (j * (H * W))[:, None]  # column-major position in the stack
        r = torch.searchsorted(self.ends, q, right=True) - self.first[j][:, None]
        return (r & 1).to(torch.uint8)

    def lookup_stack(self, q: torch.Tensor, j: np.ndarray, moff: np.ndarray) -> torch.Tensor:
        t = lambda a: torch.from_numpy(np.asarray(a, dtype=np.int64)).to(self.device)  # noqa: E731
        return self.lookup(t(j), q.to(torch.int64) - t(moff)[:, None])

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
        sel = torch.as_tensor(np.asarray(geo, dtype=np.int64).reshape(k, 5)[:, 0], device=dev)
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

    fg / env come back as (K, n, C) views of one channel-first (K, 8, ~n_fg + n_env) buffer
    (what the network's 1-d convolutions read); fg_pix / env_pix as views of one (K, ~n)
    tensor; fg_idx / env_idx, when not injected, as broadcast -1s.
    """
    if cfg.layout == "pointtrack":
        if fg_pix is not None or env_pix is not None:
            raise ValueError("the pointtrack layout takes injected ranks (fg_idx / env_idx), not pixel positions")
        from motskit.models.pointtrack.pointcloud_exact import pointtrack_point_clouds

        return pointtrack_point_clouds(image, masks, classes, cfg, generator, select, fg_idx, env_idx)
    dev = masks.device
    if len(masks.shape) != 3 or tuple(image.shape[:2]) != tuple(masks.shape[1:]) or image.dim() != 3 or image.shape[2] != 3:
        raise ValueError(f"image {tuple(image.shape)} and masks {tuple(masks.shape)} must be (H, W, 3) and (M, H, W)")
    m_all, H, W = masks.shape
    classes = torch.as_tensor(classes, device=dev).to(torch.int64).reshape(-1)
    if len(classes) != m_all:
        raise ValueError(f"{len(classes)} classes for {m_all} masks")
    sel = torch.arange(m_all, device=dev) if select is None else torch.as_tensor(select, device=dev).to(torch.int64)
    k = len(sel)
    nf, ne = cfg.n_fg, cfg.n_env
    src = masks if isinstance(masks, RLEMasks) else _Bitmaps(masks)

    # tight boxes of all M masks: given (e.g. from the RLEs), or from one pass over the masks
    boxes = src.boxes() if boxes is None else torch.as_tensor(boxes, device=dev).to(torch.int64).reshape(m_all, 4)
    # box geometry, environment pairs and box codes of the K objects on the host (a few
    # dozen numbers each: numpy's per-op cost is a fraction of torch's), as (x, y) columns
    sel_np = np.arange(m_all) if select is None else sel.cpu().numpy()
    cls_np = classes.cpu().numpy()
    mbn = boxes.cpu().numpy()
    tb = mbn[sel_np]
    nz = (tb[:, 2] > tb[:, 0]) & (tb[:, 3] > tb[:, 1])
    tb = tb * nz[:, None]  # tight boxes, zeros for empty masks
    lo, hi = tb[:, :2], tb[:, 2:]  # (x, y) corners, hi exclusive
    gr = np.floor(cfg.grow * (hi - lo)).astype(np.int64)  # int(0.2 w), int(0.2 h)
    clo = np.maximum(lo - gr, 0)
    chi = np.minimum(hi + gr, np.array([W, H]))  # grown box, clipped, exclusive
    csz = chi - clo
    # environment categories: the other masks whose boxes meet the object's crop
    meet = ((mbn[None, :, 0] < chi[:, 0, None]) & (mbn[None, :, 1] < chi[:, 1, None]) & (mbn[None, :, 2] > clo[:, 0, None])
            & (mbn[None, :, 3] > clo[:, 1, None]) & nz[:, None])  # (K, M)
    meet[np.arange(k), sel_np] = False
    pk_np, pj_np = np.nonzero(meet)

    # mask pixels and centre of mass from row / column sums over the tight boxes only
    fg_count, cy, cx = src.box_stats(np.stack([sel_np, lo[:, 1], hi[:, 1], lo[:, 0], hi[:, 0]], 1))
    fg_np = fg_count.cpu().numpy()
    env_np = csz[:, 0] * csz[:, 1] - fg_np
    env_count = torch.from_numpy(env_np).to(dev)
    injected_ranks = fg_idx is not None or env_idx is not None
    if injected_ranks or fg_pix is not None or env_pix is not None:
        t = lambda a: torch.from_numpy(np.ascontiguousarray(a, dtype=np.int64)).to(dev)  # noqa: E731
        if injected_ranks:
            if not isinstance(src, _Bitmaps):
                raise ValueError("injected ranks need bitmap masks (inject pixel positions with RLE masks)")
            fpix, epix, fg_idx, env_idx = _rank_pixels(src.u8, sel, t(clo[:, 1]), t(clo[:, 0]), t(csz[:, 1]),
                                                       t(csz[:, 0]), t(nz).bool(), W, cfg, generator, fg_idx, env_idx)
        else:
            if fg_pix is None or env_pix is None:
                raise ValueError("inject both fg_pix and env_pix")
            fpix = torch.as_tensor(fg_pix, device=dev).to(torch.int64)
            epix = torch.as_tensor(env_pix, device=dev).to(torch.int64)
            _check_pixels(src, sel, fpix, epix, (k, nf), (k, ne), fg_count, env_count,
                          t(clo[:, 1]), t(chi[:, 1] - 1), t(clo[:, 0]), t(chi[:, 0] - 1), W)
        pix = ip = torch.cat([fpix, epix], 1)
        fcol, ecol = slice(0, nf), slice(nf, nf + ne)
    else:
        regions = np.concatenate([np.stack([lo[:, 1], lo[:, 0], hi[:, 1] - lo[:, 1], hi[:, 0] - lo[:, 0]], 1),
                                  np.stack([clo[:, 1], clo[:, 0], csz[:, 1], csz[:, 0]], 1)])
        ip = _accept_sample(src, sel_np, regions, np.concatenate([fg_np, env_np]), nf, ne, generator)
        pix = ip.to(torch.int64)
        fcol, ecol = slice(1, nf + 1), slice(nf + 2, nf + ne + 2)  # the sampler's layout (see there)
        fpix, epix = pix[:, fcol], pix[:, ecol]
    if not injected_ranks:
        fg_idx = torch.full((k, 1), -1, dtype=torch.int64, device=dev).expand(k, nf)
        env_idx = torch.full((k, 1), -1, dtype=torch.int64, device=dev).expand(k, ne)

    # features of all points, written into one channel-first buffer: B, G, R, dv, du, code
    n = pix.shape[1]
    feat = torch.empty((k, 8, n), dtype=torch.float32, device=dev)
    ip = ip.to(torch.int32) if H * W * 3 < 2 ** 31 else pix
    flat_img, ipv = image.reshape(-1), ip.view(-1)  # one gather per channel beats 3-byte rows
    col = torch.stack([flat_img[c::3].index_select(0, ipv) for c in range(3)]).view(3, k, n)
    torch.div(col.transpose(0, 1), 255.0, out=feat[:, :3])
    # offsets to the centre of mass (pixel positions are exact in float32 below 2^24 = 16.7 M
    # pixels; larger images take float64)
    ft = torch.float32 if H * W < 2 ** 24 else torch.float64
    pf = ip.to(ft)
    py = pf.div(W).floor_()
    px = pf.sub_(py, alpha=W)
    torch.sub(py, cy.to(ft)[:, None], out=feat[:, 3])
    torch.sub(px, cx.to(ft)[:, None], out=feat[:, 4])
    feat[:, 3:5].div_(cfg.offset_scale)

    # environment category codes: look the sampled pixels up in the other masks whose
    # boxes meet the object's crop; priority same class > other class > ignore > background,
    # the best over each object's pairs (contiguous: pk is sorted) from a padded (K, P, n_env)
    # gather of the pairs' priorities (a zero row pads)
    if cfg.class_aware:
        prio = np.where(cls_np[pj_np] == cls_np[sel_np][pk_np], 3, np.where(cls_np[pj_np] == IGNORE, 1, 2))
    else:
        prio = np.where(cls_np[pj_np] == cls_np[sel_np][pk_np], 3, 0)
    npair = len(pk_np)
    if npair:
        per = np.bincount(pk_np, minlength=k)
        ar = np.arange(int(per.max()))
        pad = np.where(ar < per[:, None], np.cumsum(per)[:, None] - per[:, None] + ar, npair)
        pk, pp, pd = (torch.from_numpy(a).to(dev) for a in (pk_np.astype(np.int64), prio.astype(np.uint8)[:, None],
                                                           pad.reshape(-1)))
        # the sampled environment pixels as positions in the flat mask stack of each pair's mask
        big = m_all * H * W >= 2 ** 31
        moff_pairs = (pj_np * (H * W)).astype(np.int64 if big else np.int32)
        q = ip[:, ecol].index_select(0, pk).to(torch.int64 if big else torch.int32).add_(
            torch.from_numpy(moff_pairs[:, None]).to(dev))
        hit = src.lookup_stack(q, pj_np, moff_pairs).mul_(pp)
        hit = torch.cat([hit, hit.new_zeros(1, ne)]).index_select(0, pd).view(k, -1, ne)
        best = hit.amax(1).to(torch.int32)
    else:
        best = torch.zeros((k, ne), dtype=torch.int32, device=dev)
    table = torch.tensor([CATEGORY_CODES[c] for c in (LABEL_BACKGROUND, LABEL_IGNORE, LABEL_OTHER_CLASS,
                                                      LABEL_SAME_CLASS)], dtype=torch.float32, device=dev)
    feat[:, 5:, ecol].copy_(table.t().index_select(1, best.view(-1)).view(3, k, ne).transpose(0, 1))
    fg_feat = feat[:, :5, fcol].transpose(1, 2)
    env_feat = feat[:, :, ecol].transpose(1, 2)
    # objects without mask / environment pixels: all-zero features (as PointTrack)
    for i in np.flatnonzero(fg_np == 0).tolist():
        fg_feat[i] = 0
    for i in np.flatnonzero(env_np <= 0).tolist():
        env_feat[i] = 0

    if train and cfg.shift_sigma > 0:
        fg_feat[..., 3:5] += torch.randn(fg_feat[..., 3:5].shape, generator=generator, device=dev) * cfg.shift_sigma
        env_feat[..., 3:5] += torch.randn(env_feat[..., 3:5].shape, generator=generator, device=dev) * cfg.shift_sigma

    bcode = torch.from_numpy(_box_code_np(tb, (H, W), cfg) * nz[:, None].astype(np.float32)).to(dev)
    return PointClouds(fg_feat, env_feat, bcode, fg_idx, env_idx, fg_count, env_count,
                       torch.from_numpy(tb.astype(np.int64)).to(dev), torch.stack([cy, cx], dim=1), fpix, epix)


def _box_code_np(boxes: np.ndarray, image_size: tuple[int, int], cfg: PointCloudConfig) -> np.ndarray:
    """`box_code` in float32 numpy on the host for one frame's (K, 4) boxes."""
    h, w = KITTI_SIZE if cfg.box_norm == "kitti" else image_size
    b = boxes.astype(np.float32) / np.array([w, h, w, h], dtype=np.float32)
    v = np.stack([(b[:, 0] + b[:, 2]) / 2, (b[:, 1] + b[:, 3]) / 2,
                  b[:, 2] - b[:, 0] + 1, b[:, 3] - b[:, 1] + 1], 1) * np.float32(100)
    freq = (1.0 / (1000.0 ** (np.arange(cfg.box_freqs, dtype=np.float32) / cfg.box_freqs))).astype(np.float32)
    a = (v[:, :, None] * freq[None, None, :]).reshape(len(b), -1)
    return np.concatenate([np.sin(a), np.cos(a)], 1).astype(np.float32)


def _box_stats(flat, shape, geo, dev):
    """Mask pixels and centre of mass (row, col; float64, exact sums) of objects given as
    (K, 5) [mask index, row0, row1, col0, col1] (exclusive): a row and a column sum over each
    tight box only (a strided view: nothing outside the box is read), then segment sums."""
    k = len(geo)
    if not k:
        z = torch.zeros(0, dtype=torch.int64, device=dev)
        return z, z.to(torch.float64), z.to(torch.float64)
    _, H, W = shape
    # a sum of n 0/1 bytes is exact in uint8 (no widening copy) for n < 256, else in int16
    # (n < 2^15) or int32; torch.cat promotes
    wide = torch.int16 if max(H, W) < 2 ** 15 else torch.int32
    g = np.asarray(geo, dtype=np.int64).reshape(k, 5)
    nr, nc = g[:, 2] - g[:, 1], g[:, 4] - g[:, 3]
    o0 = flat.storage_offset()
    u8 = torch.uint8
    rows, cols = [], []
    for j, a, b, c, d in g.tolist():
        v = flat.as_strided((b - a, d - c), (W, 1), o0 + (j * H + a) * W + c)
        rows.append(v.sum(1, dtype=u8 if d - c < 256 else wide))
        cols.append(v.sum(0, dtype=u8 if b - a < 256 else wide))
    # weights of the sums: rows (1, row), columns (column), by segment
    r_abs = np.arange(nr.sum()) - np.repeat(np.cumsum(nr) - nr - g[:, 1], nr)
    c_abs = np.arange(nc.sum()) - np.repeat(np.cumsum(nc) - nc - g[:, 3], nc)
    seg_r, seg_c, r_abs, c_abs = (torch.from_numpy(x).to(dev) for x in (np.repeat(np.arange(k), nr), np.repeat(np.arange(k), nc), r_abs, c_abs))
    rv, cv = torch.cat(rows).to(torch.int64), torch.cat(cols).to(torch.int64)
    z = torch.zeros(k, dtype=torch.int64, device=dev)
    cnt = z.index_add(0, seg_r, rv)
    sy = z.index_add(0, seg_r, rv * r_abs)
    sx = z.index_add(0, seg_c, cv * c_abs)
    n = cnt.clamp(min=1).to(torch.float64)
    return cnt, sy.to(torch.float64) / n, sx.to(torch.float64) / n


# acceptance sampling: objects whose acceptance rate is below this are sampled exactly
_EXACT_BELOW = 1 / 32


def _accept_sample(src, sel, regions, good, n_fg, n_env, generator):
    """Uniform samples with replacement of the mask pixels in each object's tight box and of
    the non-mask pixels in its grown box -> (K, n_fg + n_env + 2) flat pixel positions (int32
    unless the mask stack has 2^31 pixels or more): per object [-, n_fg mask points, -, n_env
    environment points] (- : a pixel of the box).

    regions: (2K, 4) numpy (row0, col0, h, w): K tight boxes, then K grown boxes; good: (2K,)
    their mask pixels, then their environment pixels. All 2K rows are sampled together.
    A candidate is one 31-bit draw of the generator (int32 `random_`): its low 16 bits give
    the row, its high 15 bits the column, each by Lemire's multiply-shift with rejection
    (a part x in [0, 2^b) gives (x * h) >> b, rejected when (x * h) mod 2^b < 2^b mod h), so
    every pixel of the region is exactly equally likely. The first n candidates whose mask
    value is the wanted one (1 in the tight box, 0 in the grown box) are kept, in rounds
    until every row has its n. Rows whose acceptance rate is below 1/32 (or with a region
    side over 2^15 pixels) are drawn from their exact pixel list; rows with no such pixel
    get their region's first pixel (their features are zeroed)."""
    dev = src.device
    m_all, H, W = src.shape
    k = len(sel)
    r0, c0, h, w = regions.T
    nrow = np.repeat([n_fg, n_env], k)
    # output: per object [trash, n_fg slots, trash, n_env slots], then one last trash slot;
    # a row's rejected candidates go to its own trash slot, those beyond its n to the next
    blk = n_fg + n_env + 2
    tslot = np.concatenate([np.arange(k) * blk, np.arange(k) * blk + n_fg + 1])
    moff = np.tile(sel.astype(np.int64), 2) * (H * W)
    gbase = moff + r0 * W + c0
    area = np.maximum(h * w, 1)
    th, tw = (1 << 16) % np.maximum(h, 1), (1 << 15) % np.maximum(w, 1)  # Lemire rejection thresholds
    p = good / area * (1 - th / 2 ** 16) * (1 - tw / 2 ** 15)  # acceptance rate of a candidate
    fits = (h <= 2 ** 15) & (w <= 2 ** 15)
    exact = (good > 0) & ((good / area < _EXACT_BELOW) | ~fits)
    filled = np.where((good == 0) | exact, nrow, 0)
    small = m_all * H * W < 2 ** 31
    idt, inp = (torch.int32, np.int32) if small else (torch.int64, np.int64)
    buf = torch.empty(k * blk + 1, dtype=idt, device=dev)
    for s in np.flatnonzero(good == 0).tolist():
        buf[tslot[s] + 1:tslot[s] + 1 + nrow[s]] = int(gbase[s])
    c = _int32_constants(dev, W)
    flip = np.repeat(np.array([0, 1]), k)  # accepted = mask value XOR flip
    bitmaps = isinstance(src, _Bitmaps)
    first = True
    while True:
        todo = np.flatnonzero(filled < nrow)
        if len(todo) == 0:
            break
        # candidates: the neediest row's expectation plus ~4 sigma of its accepted count (a
        # second round is rare), capped at 2.5 n
        rem, pt = (nrow - filled)[todo].astype(np.float64), p[todo]
        m = int(min(float(((rem + 4 * np.sqrt(rem * (1 - pt)) + 4) / pt).max()), 2.5 * nrow[todo].max() + 64))
        prm = torch.from_numpy(np.stack([h, w, th, tw, flip, filled, nrow + 1, tslot], 1)[todo].astype(np.int32)).to(dev)
        hh, ww, thh, tww, fl, ft, cap, ts = (prm[:, i:i + 1] for i in range(8))
        r = torch.empty((len(todo), m), dtype=torch.int32, device=dev).random_(generator=generator)
        row, col, ok = _cells(r, hh, ww, thh, tww, c)
        cand = row.mul_(c[W]).add_(col).to(idt).add_(torch.from_numpy(gbase[todo, None].astype(inp)).to(dev))
        val = src.lookup_stack(cand, None if bitmaps else np.tile(sel, 2)[todo], None if bitmaps else moff[todo])
        acc = val.to(torch.int32).bitwise_xor_(fl).bitwise_and_(ok)
        pos = torch.cumsum(acc, 1, dtype=torch.int32)  # accepted so far
        got = pos[:, -1].tolist()
        if not first:
            pos.add_(ft)
        slot = pos.mul_(acc).clamp_(max=cap).add_(ts)
        buf.scatter_(0, slot.view(-1).to(torch.int64), cand.view(-1))
        filled[todo] = np.minimum(filled[todo] + np.asarray(got, dtype=np.int64), nrow[todo])
        first = False
    for s in np.flatnonzero(exact).tolist():  # rare: thin masks in big boxes, exact lists
        a, b, hh_, ww_ = int(r0[s]), int(c0[s]), int(h[s]), int(w[s])
        pl = (src.region(int(sel[s % k]), a, a + hh_, b, b + ww_).reshape(-1) == (1 if s < k else 0)).nonzero().reshape(-1)
        rk = sample_ranks(torch.tensor([len(pl)], device=dev), int(nrow[s]), generator)[0]
        loc = pl[rk]
        buf[tslot[s] + 1:tslot[s] + 1 + nrow[s]] = (int(gbase[s]) + torch.div(loc, ww_, rounding_mode="floor") * W
                                                    + loc % ww_).to(idt)
    buf[torch.from_numpy(tslot).to(dev)] = torch.from_numpy(gbase.astype(inp)).to(dev)  # valid pixels
    return buf[:k * blk].view(k, blk) - torch.from_numpy(moff[:k, None].astype(inp)).to(dev)


def _int32_constants(dev, *extra) -> dict:
    """0-dim int32 constants for `_cells` (a Python scalar takes a slower path in int32 ops)."""
    keys = (0xFFFF, 0x7FFF, 16, 15, 31, 1) + tuple(extra)
    return dict(zip(keys, torch.tensor(keys, dtype=torch.int32, device=dev).unbind()))


def _cells(r, h, w, th, tw, c):
    """31-bit draws r (int32, consumed) -> (row, col, ok) of cells of (h, w) regions (rows of
    r; h, w, th = 2^16 mod h, tw = 2^15 mod w broadcast against r, h, w <= 2^15): row from the
    low 16 bits, column from the high 15 bits, each by Lemire's multiply-shift; ok is 0 where
    either part falls in its rejection zone, and every cell then has the same number of
    accepted draws: (2^16 div h) * (2^15 div w)."""
    x = (r & c[0xFFFF]).mul_(h)
    row = x >> c[16]
    x.bitwise_and_(c[0xFFFF]).sub_(th)  # < 0: row part rejected
    y = r.bitwise_right_shift_(c[16]).mul_(w)
    col = y >> c[15]
    y.bitwise_and_(c[0x7FFF]).sub_(tw)  # < 0: column part rejected
    ok = x.bitwise_or_(y).bitwise_right_shift_(c[31]).add_(c[1])  # 1: both kept, 0: rejected
    return row, col, ok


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
