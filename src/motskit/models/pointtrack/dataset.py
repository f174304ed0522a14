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
from motskit.models.pointtrack.config import (
    CATEGORY_CODES,
    LABEL_BACKGROUND,
    LABEL_IGNORE,
    LABEL_OTHER_CLASS,
    LABEL_SAME_CLASS,
    PointCloudConfig,
)
from motskit.models.pointtrack.pointcloud import PointClouds, _sample_segments, box_code

OTHER_CLASS = 0  # class id given to the union of other-class instances inside a crop


@dataclass
class Crop:
    image: np.ndarray  # (h, w, 3) uint8 BGR
    labels: np.ndarray  # (h, w) uint8: 0 background, 1 self, 2 same class, 3 other class, 4 ignore
    box: np.ndarray  # (4,) tight box (x0, y0, x1, y1), exclusive, image coordinates
    image_size: tuple[int, int]  # (H, W)
    cls: int
    origin: tuple[int, int]  # (row, col) of the crop's top-left pixel in the image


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
        out[int(i)] = Crop(image[sl].copy(), lab, np.array([x0, y0, x1 + 1, y1 + 1], dtype=np.int64), (H, W), c, (int(cy0), int(cx0)))
    return out


def crop_point_clouds(crops: list[Crop], cfg: PointCloudConfig, generator: torch.Generator | None = None,
                      train: bool = False, device="cpu", fg_idx=None, env_idx=None) -> PointClouds:
    """Point clouds of K crops in one batched pass (the training path). A crop is the
    object's grown, clipped box, so its pixel lists, centre and features are the ones the
    frame builder gives (test_pointcloud checks it); the sampling core is shared."""
    dev = torch.device(device)
    k = len(crops)
    ch = torch.tensor([c.labels.shape[0] for c in crops], dtype=torch.int64)
    cw = torch.tensor([c.labels.shape[1] for c in crops], dtype=torch.int64)
    area = ch * cw
    seg_start = torch.cumsum(area, 0) - area
    lab = torch.from_numpy(np.concatenate([c.labels.reshape(-1) for c in crops])).to(dev)
    img = torch.from_numpy(np.concatenate([c.image.reshape(-1, 3) for c in crops])).to(dev)
    ch, cw, area, seg_start = ch.to(dev), cw.to(dev), area.to(dev), seg_start.to(dev)
    buf = (lab == 1).view(torch.uint8)
    sp = _sample_segments(buf, seg_start, area, ch, cw, cfg, generator, fg_idx, env_idx)
    cy = sp["cy"].to(torch.float32)[:, None]
    cx = sp["cx"].to(torch.float32)[:, None]

    org = torch.tensor([c.origin for c in crops], dtype=torch.int64, device=dev)
    img_w = torch.tensor([c.image_size[1] for c in crops], dtype=torch.int64, device=dev)

    def feats(pos, count):
        p = torch.where(count[:, None] > 0, pos, seg_start[:, None])
        loc = p - seg_start[:, None]
        r = loc // cw[:, None]
        out = torch.empty((k, pos.shape[1], 5), dtype=torch.float32, device=dev)
        out[..., :3] = img[p].to(torch.float32) / 255.0
        out[..., 3] = (r.to(torch.float32) - cy) / cfg.offset_scale
        out[..., 4] = ((loc - r * cw[:, None]).to(torch.float32) - cx) / cfg.offset_scale
        pix = (org[:, :1] + r) * img_w[:, None] + org[:, 1:] + loc - r * cw[:, None]  # image y * W + x
        return out * (count > 0)[:, None, None], p, pix

    fg, _, fpix = feats(sp["fp"], sp["fg_count"])
    env5, ep, epix = feats(sp["ep"], sp["env_count"])
    if cfg.class_aware:
        lut = [LABEL_BACKGROUND, LABEL_BACKGROUND, LABEL_SAME_CLASS, LABEL_OTHER_CLASS, LABEL_IGNORE]
    else:
        lut = [LABEL_BACKGROUND, LABEL_BACKGROUND, LABEL_SAME_CLASS, LABEL_BACKGROUND, LABEL_BACKGROUND]
    codes = torch.tensor(CATEGORY_CODES, dtype=torch.float32, device=dev)[torch.tensor(lut, device=dev)]
    env = torch.cat([env5, codes[lab[ep].to(torch.int64)]], dim=2) * (sp["env_count"] > 0)[:, None, None]
    if train and cfg.shift_sigma > 0:
        fg[..., 3:5] += torch.randn(fg[..., 3:5].shape, generator=generator, device=dev) * cfg.shift_sigma
        env[..., 3:5] += torch.randn(env[..., 3:5].shape, generator=generator, device=dev) * cfg.shift_sigma
    boxes = torch.from_numpy(np.stack([c.box for c in crops])).to(dev)
    sizes = torch.tensor([c.image_size for c in crops], device=dev)
    origin = torch.tensor([c.origin for c in crops], dtype=torch.float64, device=dev)
    cyx = torch.stack([sp["cy"], sp["cx"]], 1) + origin
    return PointClouds(fg, env, box_code(boxes, sizes, cfg), sp["fg_idx"], sp["env_idx"], sp["fg_count"],
                       sp["env_count"], boxes, cyx, fpix, epix)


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

    def preload(self, progress: bool = False) -> int:
        """Extract the crops of every frame that has a track appearance (up to the cache size)."""
        keys = sorted({(s, t) for apps in self.tracks.values() for tr in apps for s, t, _ in tr})
        keys = keys[: self.frame_cache]
        it = keys
        if progress:
            from tqdm import tqdm

            it = tqdm(keys, desc="crops", unit="frame", leave=False)
        for s, t in it:
            self.frame_crops(s, t)
        return len(keys)

    def crop(self, seq: str, t: int, oid: int) -> Crop:
        return self.frame_crops(seq, t)[oid]
