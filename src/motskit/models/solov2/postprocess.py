"""SOLOv2 inference post-processing: network outputs -> per-image instance masks.

Steps (spec section 3): sigmoid + points NMS on the category maps, score threshold,
dynamic 1x1 conv of the selected kernels over the mask features, mask threshold, drop masks
whose 1/4-scale area is <= their level's stride, maskness rescoring, top `nms_pre`,
Matrix NMS, `update_thr`, top `max_per_img`, x4 bilinear upsample, crop the padding, resize
to the original image, binarise (computed only inside each kept mask's reach, with the same
values: `_binary_masks_windowed`). Works on any device and on ONNX outputs (as tensors).

Head labels are mapped to KITTI MOTS classes (config.head_to_mots) before Matrix NMS, and
unmapped labels are dropped: with a COCO head, car/bus/truck masks of one vehicle then
suppress each other as one class instead of surviving as duplicates.
"""

from __future__ import annotations

import math

import numpy as np
import torch
import torch.nn.functional as F

from motskit.data.containers import Detections
from motskit.models.solov2.config import SOLOv2Config
from motskit.models.solov2.matrix_nms import mask_matrix_nms


def points_nms(heat: torch.Tensor) -> torch.Tensor:
    """Zero every cell that is not a local maximum: keep where heat equals its 2x2 max-pool
    (stride 1, padding 1, the window ending at the cell). heat: (B, C, S, S) probabilities."""
    hmax = F.max_pool2d(heat, 2, stride=1, padding=1)
    return heat * (hmax[:, :, :-1, :-1] == heat).to(heat.dtype)


def _upsample_masks(soft: torch.Tensor, meta: dict, chunk: int = 16) -> torch.Tensor:
    """(N, h/4, w/4) soft masks -> (N, H0, W0) soft masks at the original size: x4 bilinear
    to the padded input size, crop the padding, bilinear to the original size. The reference
    for `_binary_masks_windowed` (which computes the same values only where they can exceed
    the threshold)."""
    ph, pw = meta["pad_shape"]
    ih, iw = meta["img_shape"]
    out = []
    for i in range(0, soft.shape[0], chunk):
        m = F.interpolate(soft[None, i:i + chunk], size=(ph, pw), mode="bilinear", align_corners=False)
        m = m[:, :, :ih, :iw]
        out.append(F.interpolate(m, size=tuple(meta["ori_shape"]), mode="bilinear",
                                 align_corners=False)[0])
    return torch.cat(out) if out else soft.new_zeros((0, *meta["ori_shape"]))


def _binary_masks_full(soft: torch.Tensor, meta: dict, thr: float, out: torch.Tensor | None = None,
                       chunk: int = 8) -> torch.Tensor:
    """`_upsample_masks(soft, meta) > thr` with the same two resizes per chunk of masks, each
    chunk's threshold written straight into the bool output: no full-size float copy of all
    masks (`torch.cat`) and a chunk's float maps stay small enough to be cache-resident."""
    ph, pw = (int(v) for v in meta["pad_shape"])
    ih, iw = (int(v) for v in meta["img_shape"])
    size = tuple(int(v) for v in meta["ori_shape"])
    if out is None:
        out = torch.empty((soft.shape[0], *size), dtype=torch.bool, device=soft.device)
    for i in range(0, soft.shape[0], chunk):
        m = F.interpolate(soft[None, i:i + chunk], size=(ph, pw), mode="bilinear", align_corners=False)
        m = F.interpolate(m[:, :, :ih, :iw], size=size, mode="bilinear", align_corners=False)[0]
        torch.gt(m, thr, out=out[i:i + chunk])
    return out


def _lin(x: torch.Tensor, size: int) -> torch.Tensor:
    """(B, L) -> (B, size): 1-d linear interpolation along the last dim (align_corners False)."""
    return F.interpolate(x[None], size=size, mode="linear", align_corners=False)[0]


def _reach(lo: int, hi: int, n_in: int, n_out: int) -> tuple[int, int]:
    """Output indices [a, b) of an n_in -> n_out linear resize that may read any input index in
    [lo, hi) (conservative: a margin of 2 each side covers rounding and the clamp at 0)."""
    s = n_in / n_out
    a = math.floor((lo - 0.5) / s - 0.5) - 2
    b = math.ceil((hi + 0.5) / s - 0.5) + 2
    return max(a, 0), min(b, n_out)


def _needs(a: int, b: int, n_in: int, n_out: int) -> tuple[int, int]:
    """Input indices [lo, hi) that output indices [a, b) of an n_in -> n_out linear resize read
    (conservative by 2 each side)."""
    s = n_in / n_out
    lo = math.floor(s * (a + 0.5) - 0.5) - 2
    hi = math.floor(s * (b - 0.5) - 0.5) + 4
    return max(lo, 0), min(hi, n_in)


def _binary_masks_windowed(soft: torch.Tensor, meta: dict, thr: float, chunk: int = 16,
                           full_above: float = 0.3) -> torch.Tensor:
    """`_upsample_masks(soft, meta) > thr`, computed only inside each mask's window.

    A bilinear value is a convex combination of the cells it reads, so an output pixel can
    exceed thr >= 0 only where the cells it (transitively) reads include one above thr: the
    window is the reach of the feature-resolution box of those cells through both resizes;
    every pixel outside it is False in the reference too. Inside, each 2-d bilinear resize is
    done as two 1-d passes (along W, then along H), which give bit-identical values to
    torch's 2-d kernel on the CPU; each pass runs at full length along its axis (so every
    output index maps to the same source indices and weights) but only over the rows /
    columns the window needs, the others left at 0 (they feed only outputs that are thrown
    away). Masks are batched in chunks of similar window size (a few dozen tensor ops per
    chunk, not per mask); masks whose window covers more than `full_above` of the frame take
    the reference path (full-length passes would cost more than the 2-d resize there)."""
    n, h4, w4 = soft.shape
    ph, pw = (int(v) for v in meta["pad_shape"])
    ih, iw = (int(v) for v in meta["img_shape"])
    H0, W0 = (int(v) for v in meta["ori_shape"])
    dev = soft.device
    out = torch.zeros((n, H0, W0), dtype=torch.bool, device=dev)
    if n == 0:
        return out
    pos = soft > thr
    rows_any, cols_any = pos.any(2), pos.any(1)  # (N, h4), (N, w4)
    ar_h, ar_w = torch.arange(h4, device=dev), torch.arange(w4, device=dev)
    box = torch.stack([torch.where(rows_any, ar_h, h4).amin(1), torch.where(rows_any, ar_h, -1).amax(1) + 1,
                       torch.where(cols_any, ar_w, w4).amin(1), torch.where(cols_any, ar_w, -1).amax(1) + 1], 1)
    win, full = [], []
    for i, (r0, r1, c0, c1) in enumerate(box.tolist()):
        if r1 <= r0 or c1 <= c0:
            continue  # nothing above thr: all False
        a, b = _reach(r0, r1, h4, ph)
        R0, R1 = _reach(min(a, ih), min(b, ih), ih, H0)
        a, b = _reach(c0, c1, w4, pw)
        C0, C1 = _reach(min(a, iw), min(b, iw), iw, W0)
        if R1 <= R0 or C1 <= C0:
            continue
        if (R1 - R0) * (C1 - C0) > full_above * H0 * W0:
            full.append(i)
        else:
            win.append((i, R0, R1, C0, C1, *_needs(R0, R1, ih, H0), *_needs(C0, C1, iw, W0)))
    if len(full) == n:  # every mask takes the full-frame path: write straight into the output
        return _binary_masks_full(soft, meta, thr, out)
    for k in range(0, len(full), chunk):
        idx = torch.tensor(full[k:k + chunk], device=dev)
        out[idx] = _binary_masks_full(soft[idx], meta, thr)
    win.sort(key=lambda w: ((w[2] - w[1]) * (w[4] - w[3]), w[0]))
    for k in range(0, len(win), chunk):
        _windowed_chunk(soft, out, win[k:k + chunk], (h4, w4, ph, pw, ih, iw, H0, W0), thr)
    return out


def _windowed_chunk(soft, out, win, sizes, thr):
    """One chunk of `_binary_masks_windowed`: win = [(mask, R0, R1, C0, C1, r2a, r2b, c2a, c2b)],
    the output window and the rows / columns of the cropped stage-1 map it reads. Index lists
    are padded to the chunk's longest by repeating their last entry (a repeated row or column
    carries the same values, so the scatters below write the same value twice)."""
    h4, w4, ph, pw, ih, iw, H0, W0 = sizes
    dev = soft.device
    w = torch.tensor(win, dtype=torch.int64, device=dev)
    m, R0, R1, C0, C1, r2a, r2b, c2a, c2b = w.unbind(1)
    b = len(win)

    def span(lo, hi):  # (B, max len) indices lo.. hi-1, padded with hi-1
        n = int((hi - lo).max())
        return torch.minimum(lo[:, None] + torch.arange(n, device=dev), hi[:, None] - 1), n

    ic, nc = span(c2a, c2b)  # columns of the cropped stage-1 map
    ir, nr = span(r2a, r2b)  # rows of it
    iC, nC = span(C0, C1)  # output window columns
    iR, nR = span(R0, R1)  # output window rows
    x = _lin(soft[m].reshape(b * h4, w4), pw).view(b, h4, pw)  # stage 1 along W, all feature rows
    x = x.gather(2, ic[:, None, :].expand(b, h4, nc))  # (B, h4, nc)
    y = _lin(x.transpose(1, 2).reshape(b * nc, h4), ph).view(b, nc, ph)  # stage 1 along H
    y = y.gather(2, ir[:, None, :].expand(b, nc, nr)).transpose(1, 2)  # (B, nr, nc)
    z = soft.new_zeros((b, nr, iw)).scatter_(2, ic[:, None, :].expand(b, nr, nc), y)
    x = _lin(z.view(b * nr, iw), W0).view(b, nr, W0)  # stage 2 along W
    x = x.gather(2, iC[:, None, :].expand(b, nr, nC))  # (B, nr, nC)
    z = soft.new_zeros((b, ih, nC)).scatter_(1, ir[:, :, None].expand(b, nr, nC), x)
    y = _lin(z.transpose(1, 2).reshape(b * nC, ih), H0).view(b, nC, H0)  # stage 2 along H
    val = y.gather(2, iR[:, None, :].expand(b, nC, nR)).transpose(1, 2) > thr  # (B, nR, nC)
    # paste the windows (the padded rows / columns repeat the last one: mask them out)
    ok = ((torch.arange(nR, device=dev)[None, :, None] < (R1 - R0)[:, None, None])
          & (torch.arange(nC, device=dev)[None, None, :] < (C1 - C0)[:, None, None]))
    flat = (m[:, None, None] * (H0 * W0) + iR[:, :, None] * W0 + iC[:, None, :])[ok]
    out.view(-1)[flat] = val[ok]


def _flatten_outputs(cate_preds, kernel_preds, mask_feat, cfg: SOLOv2Config):
    """Points NMS and the flattening shared by `decode_single` and `decode_single_reference`:
    (scores (P, C) with unmapped head labels zeroed, kernels (P, E), strides (P,), lut)."""
    head_map = cfg.head_to_mots()
    num_classes = cate_preds[0].shape[0]
    e = mask_feat.shape[0]
    dev = mask_feat.device
    heat = [points_nms(c[None].sigmoid())[0] for c in cate_preds]
    scores = torch.cat([h.permute(1, 2, 0).reshape(-1, num_classes) for h in heat])      # (P, C)
    kernels = torch.cat([k.permute(1, 2, 0).reshape(-1, e) for k in kernel_preds])       # (P, E)
    strides = torch.cat([torch.full((s * s,), float(st), device=dev)
                         for s, st in zip((c.shape[-1] for c in cate_preds), cfg.strides)])
    lut = torch.zeros(num_classes, dtype=torch.long, device=dev)
    for k, v in head_map.items():
        lut[k] = v
    scores = scores * (lut > 0).to(scores.dtype)[None]          # unmapped head labels dropped
    return scores, kernels, strides, lut


def _empty(meta, dev):
    return (torch.zeros((0, *meta["ori_shape"]), dtype=torch.bool, device=dev),
            torch.zeros(0, device=dev), torch.zeros(0, dtype=torch.long, device=dev))


def _candidate_masks(mask_feat: torch.Tensor, kernels: torch.Tensor, thr: float, chunk: int = 64):
    """Dynamic 1x1 conv of every candidate's kernel over the mask features (the reference's
    own `conv2d` call), then sigmoid (in place), binary mask, area and maskness sum in chunks
    of `chunk` candidates, so that each chunk's maps are cache-sized and no candidate's map is
    copied. Same values as the reference's `.sigmoid()`, `> thr`, `.sum()` and
    `(soft * binary).sum()` (the areas are integer sums, exact in float32; soft * 1.0 and
    soft * 0.0 are the reference's products; the tests pin this bit for bit).
    Returns soft (P, h*w), binary (P, h*w) bool, area (P,) float, maskness sum (P,)."""
    p = kernels.shape[0]
    soft = F.conv2d(mask_feat[None], kernels[:, :, None, None])[0].view(p, -1)
    binary = torch.empty(soft.shape, dtype=torch.bool, device=soft.device)
    area = torch.empty(p, dtype=torch.float32, device=soft.device)
    msum = torch.empty(p, dtype=soft.dtype, device=soft.device)
    exact = soft.dtype == torch.float32  # integer sums of 0/1 are exact in float32 (not in half / bfloat16)
    for i in range(0, p, chunk):
        s = soft[i:i + chunk].sigmoid_()
        b = binary[i:i + chunk]
        torch.gt(s, thr, out=b)
        bf = b.to(s.dtype)
        if exact:
            torch.sum(bf, 1, out=area[i:i + chunk])
        else:
            area[i:i + chunk] = b.sum(1).float()
        torch.sum(bf.mul_(s), 1, out=msum[i:i + chunk])
    return soft, binary, area, msum


def decode_single(cate_preds: list[torch.Tensor], kernel_preds: list[torch.Tensor],
                  mask_feat: torch.Tensor, meta: dict, cfg: SOLOv2Config, min_score: float = 0.0):
    """One image. cate_preds: per level (C, S, S) logits; kernel_preds: per level (E, S, S);
    mask_feat: (E, h/4, w/4). Returns (masks (N, H0, W0) bool, scores (N,), labels (N,)
    KITTI MOTS class ids), sorted by descending score; masks may still overlap.
    min_score: drop final scores below it before the (costly) full-size upsampling; 0 keeps
    SOLOv2's own output (update_thr), which is what mask AP needs.

    The same output as `decode_single_reference` (the spec's steps written plainly; the tests
    pin the two equal), computed with less memory traffic: candidates' maps in cache-sized
    chunks (`_candidate_masks`), no copies of the candidates the area filter drops (only the
    `nms_pre` best are gathered for Matrix NMS), and the final masks by `_binary_masks_windowed`."""
    dev = mask_feat.device
    scores, kernels, strides, lut = _flatten_outputs(cate_preds, kernel_preds, mask_feat, cfg)
    cell, cls = torch.nonzero(scores > cfg.score_thr, as_tuple=True)
    if cell.numel() == 0:
        return _empty(meta, dev)
    h4, w4 = mask_feat.shape[-2:]
    soft, binary, area, msum = _candidate_masks(mask_feat, kernels[cell], cfg.mask_thr)
    kept = torch.nonzero(area > strides[cell], as_tuple=True)[0]
    if kept.numel() == 0:
        return _empty(meta, dev)
    sc = scores[cell[kept], cls[kept]] * msum[kept] / area[kept]
    labels = lut[cls[kept]]
    order = torch.argsort(sc, descending=True, stable=True)   # mask_matrix_nms's own order
    if cfg.nms_pre > 0:
        order = order[:cfg.nms_pre]
    rows = kept[order]
    sc, labels, idx = mask_matrix_nms(binary[rows], labels[order], sc[order], area[rows], 0, cfg.max_per_img,
                                      cfg.kernel, cfg.sigma_nms, cfg.update_thr)
    if min_score > 0:
        keep = sc >= min_score
        sc, labels, idx = sc[keep], labels[keep], idx[keep]
    if idx.numel() == 0:
        return _empty(meta, dev)
    fin = soft[rows[idx]].view(-1, h4, w4)
    if cfg.mask_thr >= 0:  # windowed: same masks, computed only where they can be above mask_thr
        masks = _binary_masks_windowed(fin, meta, cfg.mask_thr)
    else:
        masks = _upsample_masks(fin, meta) > cfg.mask_thr
    return masks, sc, labels


def decode_single_reference(cate_preds: list[torch.Tensor], kernel_preds: list[torch.Tensor],
                            mask_feat: torch.Tensor, meta: dict, cfg: SOLOv2Config, min_score: float = 0.0):
    """`decode_single` written step by step as the spec (and mmdetection) state it: dynamic
    conv of every candidate, area filter by copying, Matrix NMS, full-frame upsampling of the
    kept masks. The reference the fast path is tested and benchmarked against."""
    dev = mask_feat.device
    scores, kernels, strides, lut = _flatten_outputs(cate_preds, kernel_preds, mask_feat, cfg)
    cell, cls = torch.nonzero(scores > cfg.score_thr, as_tuple=True)
    if cell.numel() == 0:
        return _empty(meta, dev)
    sc = scores[cell, cls]
    soft = F.conv2d(mask_feat[None], kernels[cell][:, :, None, None])[0].sigmoid()
    binary = soft > cfg.mask_thr
    area = binary.flatten(1).sum(1).float()
    keep = area > strides[cell]
    if not bool(keep.any()):
        return _empty(meta, dev)
    soft, binary, area, sc, cls = soft[keep], binary[keep], area[keep], sc[keep], cls[keep]
    sc = sc * (soft * binary).flatten(1).sum(1) / area
    labels = lut[cls]
    sc, labels, idx = mask_matrix_nms(binary, labels, sc, area, cfg.nms_pre, cfg.max_per_img,
                                      cfg.kernel, cfg.sigma_nms, cfg.update_thr)
    if min_score > 0:
        keep = sc >= min_score
        sc, labels, idx = sc[keep], labels[keep], idx[keep]
    if idx.numel() == 0:
        return _empty(meta, dev)
    return _upsample_masks(soft[idx], meta) > cfg.mask_thr, sc, labels


def postprocess(cate_preds: list[torch.Tensor], kernel_preds: list[torch.Tensor],
                mask_feats: torch.Tensor, metas: list[dict], cfg: SOLOv2Config,
                disjoint: bool = True, min_score: float = 0.0, reference: bool = False) -> list[Detections]:
    """Batched network outputs -> one Detections per image (bitmaps at the original size;
    KITTI MOTS classes; with disjoint=True overlaps go to the higher score). reference=True
    decodes with `decode_single_reference` (same output, slower; for tests and benchmarks)."""
    decode = decode_single_reference if reference else decode_single
    out = []
    for b, meta in enumerate(metas):
        masks, scores, labels = decode([c[b] for c in cate_preds], [k[b] for k in kernel_preds],
                                              mask_feats[b], meta, cfg, min_score)
        h, w = meta["ori_shape"]
        if masks.shape[0] == 0:
            det = Detections(h, w, np.zeros(0), np.zeros(0), np.zeros(0),
                             bitmaps=np.zeros((0, h, w), bool))
        else:
            det = Detections.from_bitmaps(masks.cpu().numpy(), labels.cpu().numpy(),
                                          scores.float().cpu().numpy())
        out.append(det.disjoint() if disjoint else det)
    return out
