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

Sampling draws, per object, uniform *ranks* into its pixel lists (`sample_ranks`: segment
counts times a seeded torch.rand, floored); the lists are the object's mask pixels and
its environment pixels in row-major image order. Ranks can be injected (`fg_idx`,
`env_idx`), which is how tests compare against the numpy reference object by object.
Everything after the box computation works on the padded crops (K, Hc, Wc) only, so the
cost scales with the crop area, not with N x H x W.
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
    """Features of K objects plus what produced them (ranks, counts, boxes, centres)."""

    fg: torch.Tensor  # (K, n_fg, 5) float32
    env: torch.Tensor  # (K, n_env, 8) float32
    box: torch.Tensor  # (K, box_dim) float32
    fg_idx: torch.Tensor  # (K, n_fg) int64 ranks into the mask pixel list
    env_idx: torch.Tensor  # (K, n_env) int64 ranks into the environment pixel list
    fg_count: torch.Tensor  # (K,) mask pixels
    env_count: torch.Tensor  # (K,) environment pixels
    boxes: torch.Tensor  # (K, 4) tight boxes (x0, y0, x1, y1), exclusive upper bound
    centres: torch.Tensor  # (K, 2) centre of mass (row, col), float64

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


def _codes(device) -> torch.Tensor:
    return torch.tensor(CATEGORY_CODES, dtype=torch.float32, device=device)


def build_point_clouds(
    image: torch.Tensor,
    masks: torch.Tensor,
    classes: torch.Tensor,
    cfg: PointCloudConfig,
    generator: torch.Generator | None = None,
    select: torch.Tensor | None = None,
    fg_idx: torch.Tensor | None = None,
    env_idx: torch.Tensor | None = None,
    train: bool = False,
    boxes: torch.Tensor | None = None,
) -> PointClouds:
    """Point clouds of objects `select` (default: all) of one frame.

    image: (H, W, 3) uint8 or float (0..255) BGR, on the device. masks: (M, H, W) bool, all
    instances of the frame (they define the environment labels). classes: (M,) KITTI MOTS
    class ids. generator: seeds the ranks (and the training jitter). fg_idx / env_idx:
    injected ranks (K, n_fg) / (K, n_env) instead of sampling. boxes: (M, 4) tight boxes
    (x0, y0, x1, y1), exclusive, of all masks if known (saves a pass over the masks).
    """
    dev = masks.device
    if masks.dim() != 3 or image.shape[:2] != masks.shape[1:] or image.dim() != 3 or image.shape[2] != 3:
        raise ValueError(f"image {tuple(image.shape)} and masks {tuple(masks.shape)} must be (H, W, 3) and (M, H, W)")
    m_all, H, W = masks.shape
    classes = torch.as_tensor(classes, device=dev).to(torch.int64).reshape(-1)
    if len(classes) != m_all:
        raise ValueError(f"{len(classes)} classes for {m_all} masks")
    sel = torch.arange(m_all, device=dev) if select is None else torch.as_tensor(select, device=dev).to(torch.int64)
    k = len(sel)
    u8 = masks.view(torch.uint8) if masks.dtype == torch.bool else (masks != 0).view(torch.uint8)

    # tight boxes of all M masks: given (e.g. from the RLEs), or from the masks
    if boxes is None:
        boxes = mask_boxes(u8)
    boxes = torch.as_tensor(boxes, device=dev).to(torch.int64).reshape(m_all, 4)
    mb = boxes
    tb = boxes[sel]
    nonempty = (tb[:, 2] > tb[:, 0]) & (tb[:, 3] > tb[:, 1])
    x0 = torch.where(nonempty, tb[:, 0], 0); y0 = torch.where(nonempty, tb[:, 1], 0)
    x1 = torch.where(nonempty, tb[:, 2] - 1, 0); y1 = torch.where(nonempty, tb[:, 3] - 1, 0)  # inclusive
    bh = y1 - y0 + 1
    bw = x1 - x0 + 1
    gy = (cfg.grow * bh.to(torch.float64)).floor().to(torch.int64)
    gx = (cfg.grow * bw.to(torch.float64)).floor().to(torch.int64)
    cy0 = (y0 - gy).clamp(min=0); cy1 = (y1 + gy).clamp(max=H - 1)
    cx0 = (x0 - gx).clamp(min=0); cx1 = (x1 + gx).clamp(max=W - 1)
    ch = (cy1 - cy0 + 1) * nonempty
    cw = (cx1 - cx0 + 1) * nonempty + ~nonempty  # width 1 keeps the divisions defined

    # ragged crops of the objects' own masks, concatenated row-major into one flat buffer
    # (one slice copy per object: the data copied is only the crops)
    area = ch * cw
    seg_end = torch.cumsum(area, 0)
    seg_start = seg_end - area
    bx = torch.stack([sel, cy0, cy0 + ch, cx0, cx0 + cw, seg_start, nonempty], 1).tolist()
    buf = u8.new_empty(int(seg_end[-1]) if k else 0)
    for j, a, b, c, d, o, ok in bx:
        if ok:
            buf[o:o + (b - a) * (d - c)].view(b - a, d - c).copy_(u8[j, a:b, c:d])
    sp = _sample_segments(buf, seg_start, area, ch, cw, cfg, generator, fg_idx, env_idx)
    fg_count, env_count, fp, ep, fg_idx, env_idx = sp["fg_count"], sp["env_count"], sp["fp"], sp["ep"], sp["fg_idx"], sp["env_idx"]
    cy = cy0.to(torch.float64) + sp["cy"]
    cx = cx0.to(torch.float64) + sp["cx"]
    fy, fx = _rowcol(fp, fg_count, seg_start, cw, cy0, cx0)
    ey, ex = _rowcol(ep, env_count, seg_start, cw, cy0, cx0)
    cy32, cx32 = cy.to(torch.float32)[:, None], cx.to(torch.float32)[:, None]
    fg_feat = _features(image, fy, fx, cy32, cx32, cfg) * (fg_count > 0)[:, None, None]  # (K, n_fg, 5)
    eflat = ey * W + ex
    env_feat = _features(image, ey, ex, cy32, cx32, cfg, eflat)  # (K, n_env, 5)

    # environment category codes: look the sampled pixels up in the other masks whose
    # boxes meet the object's crop; priority same class > other class > ignore > background
    n_env = cfg.n_env
    meet = ((mb[None, :, 0] <= cx1[:, None]) & (mb[None, :, 2] > cx0[:, None])
            & (mb[None, :, 1] <= cy1[:, None]) & (mb[None, :, 3] > cy0[:, None]))  # (K, M)
    meet[torch.arange(k, device=dev), sel] = False
    pk, pj = meet.nonzero(as_tuple=True)
    own = classes[sel]
    if cfg.class_aware:
        prio = torch.where(classes[pj] == own[pk], 3, torch.where(classes[pj] == IGNORE, 1, 2))
    else:
        prio = torch.where(classes[pj] == own[pk], 3, 0)
    hit = u8.reshape(-1)[eflat[pk] + (pj * (H * W))[:, None]].to(torch.int32) * prio.to(torch.int32)[:, None]
    best = torch.zeros((k, n_env), dtype=torch.int32, device=dev)  # (K, n_env) best priority
    if len(pk):
        best.scatter_reduce_(0, pk[:, None].expand_as(hit), hit, "amax")
    lut = torch.tensor([LABEL_BACKGROUND, LABEL_IGNORE, LABEL_OTHER_CLASS, LABEL_SAME_CLASS], device=dev)
    code = _codes(dev)[lut][best.to(torch.int64)]
    env_feat = torch.cat([env_feat, code], dim=2) * (env_count > 0)[:, None, None]

    if train and cfg.shift_sigma > 0:
        fg_feat[..., 3:5] += torch.randn(fg_feat[..., 3:5].shape, generator=generator, device=dev) * cfg.shift_sigma
        env_feat[..., 3:5] += torch.randn(env_feat[..., 3:5].shape, generator=generator, device=dev) * cfg.shift_sigma

    tight = torch.stack([x0, y0, x1 + 1, y1 + 1], dim=1) * nonempty[:, None]
    bcode = box_code(tight, (H, W), cfg) * nonempty[:, None]
    return PointClouds(fg_feat, env_feat, bcode, fg_idx, env_idx, fg_count, env_count, tight,
                       torch.stack([cy, cx], dim=1))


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
    zeros for empty masks. Row occupancy reads the rows as the widest integer words that
    divide W (a word of 0/1 bytes is > 0 iff a byte is set); columns need a byte-wise max."""
    m, H, W = u8.shape
    dev = u8.device
    u8 = u8.contiguous()
    word = next((d for d, nb in ((torch.int64, 8), (torch.int32, 4), (torch.int16, 2)) if W % nb == 0), None)
    rows = (u8.view(word) if word is not None else u8).amax(2) > 0  # (M, H)
    cols = u8.amax(1) > 0  # (M, W)
    ar_h = torch.arange(H, device=dev)
    ar_w = torch.arange(W, device=dev)
    out = torch.stack([torch.where(cols, ar_w, W).amin(1), torch.where(rows, ar_h, H).amin(1),
                       torch.where(cols, ar_w, -1).amax(1) + 1, torch.where(rows, ar_h, -1).amax(1) + 1], 1)
    return torch.where(rows.any(1)[:, None], out, 0)


def _rowcol(pos, count, seg_start, cw, cy0, cx0):
    """Flat crop-buffer positions (K, n) -> image rows and columns. Objects with an empty
    pixel list get their crop's first pixel (their features are zeroed)."""
    p = torch.where(count[:, None] > 0, pos - seg_start[:, None], 0)
    r = p // cw[:, None]
    return cy0[:, None] + r, cx0[:, None] + (p - r * cw[:, None])


def _features(img, py, px, cy, cx, cfg, flat=None) -> torch.Tensor:
    """Colour (/255) and offsets to the centre of mass (/offset_scale) -> (K, n, 5).
    cy, cx: (K, 1) float32."""
    h, w = img.shape[:2]
    flat = py * w + px if flat is None else flat
    out = torch.empty((*py.shape, 5), dtype=torch.float32, device=py.device)
    out[..., :3] = img.reshape(h * w, 3).index_select(0, flat.reshape(-1)).reshape(*py.shape, 3)
    out[..., :3] /= 255.0
    out[..., 3] = (py.to(torch.float32) - cy) / cfg.offset_scale
    out[..., 4] = (px.to(torch.float32) - cx) / cfg.offset_scale
    return out


def frame_tensors(image_bgr, masks, device) -> tuple[torch.Tensor, torch.Tensor]:
    """numpy (H, W, 3) uint8 + (N, H, W) bool (or tensors) -> tensors on `device`."""
    img = image_bgr if isinstance(image_bgr, torch.Tensor) else torch.from_numpy(np.ascontiguousarray(image_bgr))
    m = masks if isinstance(masks, torch.Tensor) else torch.from_numpy(np.ascontiguousarray(masks, dtype=bool))
    return img.to(device), m.to(device)
