"""Training data for the embedder: tracks and per-instance crops of ground-truth objects from
a KITTI MOTS layout root (the real dataset as downloaded, or `motskit synth` output).

A track is one (sequence, object id) of a trained class with its appearances (frames where
its mask has at least `min_area` pixels) in frame order. A crop is the object's grown box
(spec §1, as PointTrack pre-extracts them): the image patch and a label patch
(1 the object, 2 other instances of its class, 3 instances of other classes, 4 ignore
regions), plus the tight box and image size for the box code. Crops are extracted per frame
on first use and kept in an LRU cache of `frame_cache` frames, so memory stays bounded on
the real dataset.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
import torch

from motskit.data.classes import IGNORE
from motskit.data.containers import Sequence
from motskit.data.kitti_mots import KittiMOTSLayout
from motskit.models.pointtrack.config import PointCloudConfig
from motskit.models.pointtrack.pointcloud import PointClouds, box_code, build_point_clouds

OTHER_CLASS = 0  # class id given to the union of other-class instances inside a crop


@dataclass
class Crop:
    image: np.ndarray  # (h, w, 3) uint8 BGR
    labels: np.ndarray  # (h, w) uint8: 0 background, 1 self, 2 same class, 3 other class, 4 ignore
    box: np.ndarray  # (4,) tight box (x0, y0, x1, y1), exclusive, image coordinates
    image_size: tuple[int, int]  # (H, W)
    cls: int


def extract_crops(image: np.ndarray, masks: np.ndarray, classes: np.ndarray, which, grow: float) -> dict[int, Crop]:
    """Crops of objects `which` (indices into masks) of one frame -> {index: Crop}."""
    H, W = masks.shape[1:]
    out = {}
    for i in which:
        ys, xs = np.nonzero(masks[i])
        if len(ys) == 0:
            continue
        y0, y1, x0, x1 = ys.min(), ys.max(), xs.min(), xs.max()
        gy, gx = int(grow * (y1 - y0 + 1)), int(grow * (x1 - x0 + 1))
        cy0, cy1 = max(y0 - gy, 0), min(y1 + gy, H - 1) + 1
        cx0, cx1 = max(x0 - gx, 0), min(x1 + gx, W - 1) + 1
        sl = (slice(cy0, cy1), slice(cx0, cx1))
        lab = np.zeros((cy1 - cy0, cx1 - cx0), dtype=np.uint8)
        c = int(classes[i])
        for prio, val in ((0, 4), (1, 3), (2, 2)):  # later wins: ignore < other < same
            for j in range(len(masks)):
                if j == i:
                    continue
                cj = int(classes[j])
                kind = 2 if cj == c else (0 if cj == IGNORE else 1)
                if kind == prio:
                    lab[masks[j][sl]] = val
        lab[masks[i][sl]] = 1
        out[int(i)] = Crop(image[sl].copy(), lab, np.array([x0, y0, x1 + 1, y1 + 1], dtype=np.int64), (H, W), c)
    return out


def crop_point_clouds(crops: list[Crop], cfg: PointCloudConfig, generator: torch.Generator | None = None,
                      train: bool = False, device="cpu") -> PointClouds:
    """Point clouds of crops, through the same batched builder as whole frames (a crop is
    the object's grown, clipped box, so growing inside it gives the crop back)."""
    parts = []
    for cr in crops:
        img = torch.from_numpy(cr.image).to(device)
        lab = torch.from_numpy(cr.labels).to(device)
        masks = torch.stack([lab == 1, lab == 2, lab == 3, lab == 4])
        classes = torch.tensor([cr.cls, cr.cls, OTHER_CLASS, IGNORE], device=device)
        pc = build_point_clouds(img, masks, classes, cfg, generator, select=torch.tensor([0], device=device),
                                train=train)
        pc.box = box_code(torch.from_numpy(cr.box[None]).to(device), cr.image_size, cfg)
        pc.boxes = torch.from_numpy(cr.box[None]).to(device)
        parts.append(pc)
    return PointClouds.cat(parts)


class TrackData:
    """Tracks of `class_ids` in `sequences` of a KITTI MOTS root, and their crops."""

    def __init__(self, root, sequences, class_ids, min_area: int = 20, min_track_len: int = 2,
                 grow: float = 0.2, frame_cache: int = 4000):
        self.layout = KittiMOTSLayout(root)
        self.sequences = list(sequences)
        self.class_ids = [int(c) for c in class_ids]
        self.grow = grow
        self.frame_cache = frame_cache
        self.gt: dict[str, Sequence] = {s: self.layout.load_gt(s) for s in self.sequences}
        # tracks[c] = list of [(seq, frame, obj id)] in frame order
        self.tracks: dict[int, list[list[tuple[str, int, int]]]] = {c: [] for c in self.class_ids}
        for s in self.sequences:
            per: dict[int, list] = {}
            seq = self.gt[s]
            for t in sorted(seq.frames):
                det = seq.frames[t]
                ok = np.isin(det.classes, self.class_ids) & (det.areas >= min_area)
                for k in np.nonzero(ok)[0]:
                    per.setdefault(int(det.ids[k]), []).append((s, t, int(det.ids[k])))
            for oid in sorted(per):
                apps = per[oid]
                if len(apps) >= min_track_len:
                    cls = int(seq.frames[apps[0][1]].classes[seq.frames[apps[0][1]].ids == oid][0])
                    self.tracks[cls].append(apps)
        self._cache: OrderedDict = OrderedDict()

    def num_tracks(self) -> dict[int, int]:
        return {c: len(v) for c, v in self.tracks.items()}

    def frame_crops(self, seq: str, t: int) -> dict[int, Crop]:
        """{object id: Crop} of every trained-class object of a frame (LRU cached)."""
        key = (seq, t)
        if key in self._cache:
            self._cache.move_to_end(key)
            return self._cache[key]
        det = self.gt[seq].frames[t]
        image = self.layout.read_image(seq, t)
        if image.shape[:2] != (det.height, det.width):
            raise ValueError(f"{self.layout.image_path(seq, t)}: image {image.shape[:2]} != GT size "
                             f"{(det.height, det.width)} (frame {t})")
        masks = det.get_bitmaps()
        which = np.nonzero(np.isin(det.classes, self.class_ids))[0]
        crops = extract_crops(image, masks, det.classes, which, self.grow)
        out = {int(det.ids[i]): c for i, c in crops.items()}
        self._cache[key] = out
        if len(self._cache) > self.frame_cache:
            self._cache.popitem(last=False)
        return out

    def crop(self, seq: str, t: int, oid: int) -> Crop:
        return self.frame_crops(seq, t)[oid]
