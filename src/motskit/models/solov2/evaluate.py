"""COCO mask AP / AP50 / AP75 of a segmenter on a KITTI MOTS layout split (pycocotools
COCOeval, iouType 'segm').

Ground truth: the car / pedestrian masks of every frame; KITTI MOTS ignore regions
(class 10) become crowd regions of every category, so detections inside them are neither
true nor false positives. Predictions are the segmenter's overlapping masks (not made
disjoint), as COCO evaluation expects.
"""

from __future__ import annotations

import contextlib
import io
import math

import numpy as np
from pycocotools import mask as mask_utils
from pycocotools.coco import COCO
from pycocotools.cocoeval import COCOeval

from motskit.data.classes import CAR, CLASS_NAMES, IGNORE, PEDESTRIAN
from motskit.data.containers import Detections


def _rles(det: Detections) -> list[dict]:
    out = []
    for r in det.get_rles():
        c = r["counts"]
        out.append({"size": list(r["size"]), "counts": c.decode("ascii") if isinstance(c, bytes) else c})
    return out


def coco_mask_ap(gts: list[Detections], preds: list[Detections], class_ids=(CAR, PEDESTRIAN)) -> dict:
    """COCO mask AP of per-frame predictions against per-frame ground truth (same order).

    Returns {'AP', 'AP50', 'AP75', 'AP50_per_class': {name: value}, 'frames', 'gt_instances',
    'detections'}; values are in [0, 1], NaN where there is no ground truth to score.
    """
    if len(gts) != len(preds):
        raise ValueError(f"{len(gts)} ground-truth frames but {len(preds)} prediction frames")
    images, anns, dets = [], [], []
    for k, (g, p) in enumerate(zip(gts, preds)):
        if (p.height, p.width) != (g.height, g.width) and len(p):
            raise ValueError(f"frame {k}: prediction size {p.height}x{p.width} != ground truth {g.height}x{g.width}")
        images.append({"id": k + 1, "height": g.height, "width": g.width})
        if len(g):
            rles = _rles(g)
            areas, boxes = g.areas, g.boxes
            for j, c in enumerate(g.classes):
                c = int(c)
                targets = list(class_ids) if c == IGNORE else ([c] if c in class_ids else [])
                x0, y0, x1, y1 = (float(v) for v in boxes[j])
                for cat in targets:
                    anns.append({"id": len(anns) + 1, "image_id": k + 1, "category_id": cat,
                                 "segmentation": rles[j], "area": float(areas[j]),
                                 "bbox": [x0, y0, x1 - x0, y1 - y0], "iscrowd": int(c == IGNORE)})
        if len(p):
            for j, r in enumerate(_rles(p)):
                if int(p.classes[j]) in class_ids:
                    dets.append({"image_id": k + 1, "category_id": int(p.classes[j]), "segmentation": r,
                                 "score": float(p.scores[j])})
    n_gt = sum(1 for a in anns if not a["iscrowd"])
    result = {"AP": math.nan, "AP50": math.nan, "AP75": math.nan,
              "AP50_per_class": {CLASS_NAMES.get(c, str(c)): math.nan for c in class_ids},
              "frames": len(gts), "gt_instances": n_gt, "detections": len(dets)}
    if n_gt == 0:
        return result
    if not dets:
        result.update(AP=0.0, AP50=0.0, AP75=0.0)
        for c in class_ids:
            if any(a["category_id"] == c and not a["iscrowd"] for a in anns):
                result["AP50_per_class"][CLASS_NAMES.get(c, str(c))] = 0.0
        return result
    with contextlib.redirect_stdout(io.StringIO()):
        coco_gt = COCO()
        coco_gt.dataset = {"images": images, "annotations": anns,
                           "categories": [{"id": c, "name": CLASS_NAMES.get(c, str(c))} for c in class_ids]}
        coco_gt.createIndex()
        coco_dt = coco_gt.loadRes(dets)
        ev = COCOeval(coco_gt, coco_dt, iouType="segm")
        ev.params.maxDets = [1, 10, 100]
        ev.evaluate()
        ev.accumulate()
        ev.summarize()
    stats = ev.stats
    for key, i in (("AP", 0), ("AP50", 1), ("AP75", 2)):
        result[key] = float(stats[i]) if stats[i] >= 0 else math.nan
    prec = ev.eval["precision"]  # [T, R, K, A, M]
    for k, c in enumerate(ev.params.catIds):
        pr = prec[0, :, k, 0, -1]
        pr = pr[pr > -1]
        result["AP50_per_class"][CLASS_NAMES.get(c, str(c))] = float(pr.mean()) if len(pr) else math.nan
    return result


def predict_split(model, dataset, device="cpu", batch_size: int = 4, progress: bool = False):
    """Run `model.predict` (a SOLOv2 module or any `motskit.models.load_segmenter` segmenter,
    on its own device) over the frames of a KittiMOTSSegDataset (no transform); returns
    (ground truth Detections incl. ignore regions, predicted Detections) per frame."""
    import torch

    gts, preds = [], []
    order = range(0, len(dataset), batch_size)
    if progress:
        from tqdm import tqdm
        order = tqdm(order, desc="eval-seg", unit="batch", dynamic_ncols=True)
    with torch.no_grad():
        for start in order:
            idx = list(range(start, min(start + batch_size, len(dataset))))
            imgs = []
            for i in idx:
                seq, t, det, ign = dataset.annotations(i)
                img = dataset.layout.read_image(seq, t)
                h, w = img.shape[:2]
                keep = [d for d in (det, ign) if len(d)]
                if keep:
                    g = Detections(h, w, np.concatenate([d.classes for d in keep]),
                                   np.ones(sum(len(d) for d in keep)), np.concatenate([d.ids for d in keep]),
                                   rles=[r for d in keep for r in d.get_rles()])
                else:
                    g = Detections.empty(h, w)
                gts.append(g)
                imgs.append(img)
            preds.extend(model.predict(imgs, min_score=0.0, disjoint=False))  # any motskit segmenter
    return gts, preds


def evaluate_segmenter(model, data_root, split: str | None = "val", device="cpu", batch_size: int = 4,
                       frame_stride: int = 1, progress: bool = False) -> dict:
    """COCO mask AP of `model` on a KITTI MOTS layout split (see coco_mask_ap)."""
    from motskit.models.solov2.dataset import KittiMOTSSegDataset

    ds = KittiMOTSSegDataset(data_root, split=split, frame_stride=frame_stride)
    gts, preds = predict_split(model, ds, device, batch_size, progress)
    out = coco_mask_ap(gts, preds)
    out["sequences"] = list(ds.seqs)
    return out


__all__ = ["coco_mask_ap", "predict_split", "evaluate_segmenter", "mask_utils"]
