"""SOLOv2 inference post-processing: network outputs -> per-image instance masks.

Steps (spec section 3): sigmoid + points NMS on the category maps, score threshold,
dynamic 1x1 conv of the selected kernels over the mask features, mask threshold, drop masks
whose 1/4-scale area is <= their level's stride, maskness rescoring, top `nms_pre`,
Matrix NMS, `update_thr`, top `max_per_img`, x4 bilinear upsample, crop the padding, resize
to the original image, binarise. Works on any device and on ONNX outputs (as tensors).

Head labels are mapped to KITTI MOTS classes (config.head_to_mots) before Matrix NMS, and
unmapped labels are dropped: with a COCO head, car/bus/truck masks of one vehicle then
suppress each other as one class instead of surviving as duplicates.
"""

from __future__ import annotations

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
    """(N, h/4, w/4) soft masks -> (N, H0, W0) soft masks at the original size."""
    ph, pw = meta["pad_shape"]
    ih, iw = meta["img_shape"]
    out = []
    for i in range(0, soft.shape[0], chunk):
        m = F.interpolate(soft[None, i:i + chunk], size=(ph, pw), mode="bilinear", align_corners=False)
        m = m[:, :, :ih, :iw]
        out.append(F.interpolate(m, size=tuple(meta["ori_shape"]), mode="bilinear",
                                 align_corners=False)[0])
    return torch.cat(out) if out else soft.new_zeros((0, *meta["ori_shape"]))


def decode_single(cate_preds: list[torch.Tensor], kernel_preds: list[torch.Tensor],
                  mask_feat: torch.Tensor, meta: dict, cfg: SOLOv2Config, min_score: float = 0.0):
    """One image. cate_preds: per level (C, S, S) logits; kernel_preds: per level (E, S, S);
    mask_feat: (E, h/4, w/4). Returns (masks (N, H0, W0) bool, scores (N,), labels (N,)
    KITTI MOTS class ids), sorted by descending score; masks may still overlap.
    min_score: drop final scores below it before the (costly) full-size upsampling; 0 keeps
    SOLOv2's own output (update_thr), which is what mask AP needs."""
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
    empty = (torch.zeros((0, *meta["ori_shape"]), dtype=torch.bool, device=dev),
             torch.zeros(0, device=dev), torch.zeros(0, dtype=torch.long, device=dev))
    cell, cls = torch.nonzero(scores > cfg.score_thr, as_tuple=True)
    if cell.numel() == 0:
        return empty
    sc = scores[cell, cls]
    soft = F.conv2d(mask_feat[None], kernels[cell][:, :, None, None])[0].sigmoid()
    binary = soft > cfg.mask_thr
    area = binary.flatten(1).sum(1).float()
    keep = area > strides[cell]
    if not bool(keep.any()):
        return empty
    soft, binary, area, sc, cls = soft[keep], binary[keep], area[keep], sc[keep], cls[keep]
    sc = sc * (soft * binary).flatten(1).sum(1) / area
    labels = lut[cls]
    sc, labels, idx = mask_matrix_nms(binary, labels, sc, area, cfg.nms_pre, cfg.max_per_img,
                                      cfg.kernel, cfg.sigma_nms, cfg.update_thr)
    if min_score > 0:
        keep = sc >= min_score
        sc, labels, idx = sc[keep], labels[keep], idx[keep]
    if idx.numel() == 0:
        return empty
    masks = _upsample_masks(soft[idx], meta) > cfg.mask_thr
    return masks, sc, labels


def postprocess(cate_preds: list[torch.Tensor], kernel_preds: list[torch.Tensor],
                mask_feats: torch.Tensor, metas: list[dict], cfg: SOLOv2Config,
                disjoint: bool = True, min_score: float = 0.0) -> list[Detections]:
    """Batched network outputs -> one Detections per image (bitmaps at the original size;
    KITTI MOTS classes; with disjoint=True overlaps go to the higher score)."""
    out = []
    for b, meta in enumerate(metas):
        masks, scores, labels = decode_single([c[b] for c in cate_preds], [k[b] for k in kernel_preds],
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
