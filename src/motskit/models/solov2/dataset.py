"""Segmentation training data: KITTI MOTS layout (txt or instance PNGs; also what
`motskit synth` writes) and COCO-format JSON (KINS inmodal masks, generic COCO), plus the
batch collation that pads images to a multiple of 32.

Each item is a sample dict (see transforms.py): image uint8 (3, H, W) RGB, masks uint8
(N, H, W), labels (N,) class indices into `class_ids` (0 car, 1 pedestrian by default), and
`meta` (source, sequence/frame or image id, original size). KITTI MOTS ignore regions
(class 10) and classes outside `class_ids` are left out of the targets.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import torch
from pycocotools import mask as mask_utils
from torch.utils.data import Dataset
from torchvision import tv_tensors

from motskit.data.classes import CAR, COCO_CATEGORY_ID_TO_MOTS, KINS_TO_MOTS, PEDESTRIAN
from motskit.data.errors import MOTSFormatError
from motskit.data.kitti_mots import KittiMOTSLayout, read_seqmap

DEFAULT_CLASS_IDS = (CAR, PEDESTRIAN)
CATEGORY_MAPS = {"kins": KINS_TO_MOTS, "coco": COCO_CATEGORY_ID_TO_MOTS}


def find_seqmap(root, split: str) -> Path:
    """The seqmap of `split` in a dataset root: <split>.seqmap, evaluate_mots.seqmap.<split>,
    seqmaps/<split>.seqmap, or a path given directly."""
    root = Path(root)
    p = Path(split)
    if p.suffix == ".seqmap" and p.is_file():
        return p
    cands = [root / f"{split}.seqmap", root / f"evaluate_mots.seqmap.{split}",
             root / "seqmaps" / f"{split}.seqmap", root / "seqmaps" / f"evaluate_mots.seqmap.{split}"]
    for c in cands:
        if c.is_file():
            return c
    raise MOTSFormatError(f"no seqmap for split {split!r} (looked for {', '.join(c.name for c in cands)})", root)


def split_sequences(root, split: str | None) -> list[str]:
    """Sequence names of a split (all sequences when split is None or 'all')."""
    layout = KittiMOTSLayout(root)
    if split in (None, "all"):
        return layout.sequences()
    seqs = list(read_seqmap(find_seqmap(root, split)))
    have = set(layout.sequences())
    missing = [s for s in seqs if s not in have]
    if missing:
        raise MOTSFormatError(f"split {split!r} names sequences without annotations: {missing}", root)
    return seqs


def _sample(image_bgr: np.ndarray, masks: np.ndarray, labels: np.ndarray, meta: dict) -> dict:
    rgb = np.ascontiguousarray(image_bgr[:, :, ::-1])
    h, w = rgb.shape[:2]
    if masks.shape[1:] != (h, w):
        raise MOTSFormatError(f"masks are {masks.shape[1:]} but the image is {(h, w)}", meta.get("image"))
    return {
        "image": tv_tensors.Image(torch.from_numpy(rgb).permute(2, 0, 1)),
        "masks": tv_tensors.Mask(torch.from_numpy(masks.astype(np.uint8))),
        "labels": torch.as_tensor(labels, dtype=torch.int64),
        "meta": meta,
    }


class KittiMOTSSegDataset(Dataset):
    """Frames of a KITTI MOTS layout root (instances_txt/ or instances/ + image_02/).

    split: a seqmap name (see find_seqmap) or None for all sequences; seqs overrides it.
    frame_stride: use every n-th frame (consecutive frames are near-duplicates).
    cache: keep each frame's decoded image and masks (bit-packed) in memory after its first
    read, so later epochs skip the PNG and RLE decoding (about 1 MB per 960x288 frame;
    each DataLoader worker holds its own cache).
    """

    def __init__(self, root, split: str | None = None, seqs: list[str] | None = None,
                 transform=None, class_ids=DEFAULT_CLASS_IDS, frame_stride: int = 1, cache: bool = False):
        self.root = Path(root)
        self.layout = KittiMOTSLayout(self.root)
        self.seqs = list(seqs) if seqs is not None else split_sequences(self.root, split)
        self.transform = transform
        self.class_ids = tuple(int(c) for c in class_ids)
        self.gt = {s: self.layout.load_gt(s) for s in self.seqs}
        self.items = []
        for s in self.seqs:
            n = self.layout.num_frames(s)
            self.items.extend((s, t) for t in range(0, n, max(1, int(frame_stride))))
        self._cache: dict[int, tuple] | None = {} if cache else None

    def __len__(self) -> int:
        return len(self.items)

    def annotations(self, i: int):
        """(seq, frame, Detections of the kept classes, Detections of the ignore regions)."""
        seq, t = self.items[i]
        det = self.gt[seq].frame(t)
        keep = np.isin(det.classes, self.class_ids)
        return seq, t, det.select(keep), det.select(det.classes == 10)

    def _read(self, i: int):
        seq, t, det, _ = self.annotations(i)
        img = self.layout.read_image(seq, t)
        h, w = img.shape[:2]
        if len(det):
            masks = det.get_bitmaps()
            labels = np.asarray([self.class_ids.index(int(c)) for c in det.classes])
        else:
            masks, labels = np.zeros((0, h, w), dtype=bool), np.zeros(0, dtype=np.int64)
        meta = {"source": str(self.root), "seq": seq, "frame": t, "orig_size": (h, w), "index": i,
                "image": str(self.layout.image_path(seq, t))}
        return img, masks, labels, meta

    def __getitem__(self, i: int) -> dict:
        if self._cache is None:
            sample = _sample(*self._read(i))
        else:
            if i not in self._cache:
                img, masks, labels, meta = self._read(i)
                sample = _sample(img, masks, labels, meta)
                self._cache[i] = (sample["image"].as_subclass(torch.Tensor).clone(),
                                  np.packbits(masks.astype(bool), axis=-1), masks.shape[-1], labels, meta)
            image, packed, w, labels, meta = self._cache[i]
            masks = np.unpackbits(packed, axis=-1, count=w)
            sample = {"image": tv_tensors.Image(image.clone()), "masks": tv_tensors.Mask(torch.from_numpy(masks)),
                      "labels": torch.as_tensor(labels, dtype=torch.int64), "meta": dict(meta)}
        return self.transform(sample) if self.transform else sample


def _ann_mask(seg, h: int, w: int, where: str) -> np.ndarray:
    """A COCO segmentation (polygon list, uncompressed or compressed RLE) -> (h, w) bool."""
    if isinstance(seg, list):
        if not seg:
            return np.zeros((h, w), dtype=bool)
        rles = mask_utils.frPyObjects([list(map(float, p)) for p in seg], h, w)
        rle = mask_utils.merge(rles)
    elif isinstance(seg, dict) and "counts" in seg:
        if isinstance(seg["counts"], list):
            rle = mask_utils.frPyObjects(seg, h, w)
        else:
            rle = dict(seg)
            if isinstance(rle["counts"], str):
                rle["counts"] = rle["counts"].encode("ascii")
        if list(rle["size"]) != [h, w]:
            raise ValueError(f"{where}: RLE size {rle['size']} != image size {[h, w]}")
    else:
        raise ValueError(f"{where}: segmentation is neither polygons nor RLE")
    return mask_utils.decode(rle).astype(bool)


class COCOSegDataset(Dataset):
    """COCO-format JSON (KINS or COCO) mapped onto the MOTS classes.

    category_map: 'kins', 'coco' or a dict {json category_id: MOTS class id}; unmapped
    categories and crowd annotations are left out. mask_key: the annotation field holding
    the mask; None picks KINS' inmodal field ('i_segm' or 'inmodal_seg') when present,
    else 'segmentation'. Images without kept annotations are still used (negatives).
    """

    MASK_KEYS = ("i_segm", "inmodal_seg", "segmentation")

    def __init__(self, json_path, image_root, category_map="coco", mask_key: str | None = None,
                 transform=None, class_ids=DEFAULT_CLASS_IDS):
        self.json_path = Path(json_path)
        self.image_root = Path(image_root)
        try:
            data = json.loads(self.json_path.read_text())
        except OSError as e:
            raise MOTSFormatError(f"cannot read: {e.strerror}", self.json_path) from None
        except json.JSONDecodeError as e:
            raise MOTSFormatError(f"invalid JSON: {e.msg} at line {e.lineno}", self.json_path, e.lineno) from None
        for key in ("images", "annotations"):
            if key not in data:
                raise MOTSFormatError(f"missing top-level key {key!r}", self.json_path)
        self.cat_map = CATEGORY_MAPS[category_map] if isinstance(category_map, str) else dict(category_map)
        self.class_ids = tuple(int(c) for c in class_ids)
        self.transform = transform
        self.images = sorted(data["images"], key=lambda im: im["id"])
        self.anns: dict[int, list[dict]] = {im["id"]: [] for im in self.images}
        for k, a in enumerate(data["annotations"]):
            if a.get("iscrowd", 0):
                continue
            if self.cat_map.get(a.get("category_id")) not in self.class_ids:
                continue
            if a.get("image_id") not in self.anns:
                raise MOTSFormatError(f"annotation {k} (id {a.get('id')}) names unknown image_id {a.get('image_id')}",
                                      self.json_path)
            self.anns[a["image_id"]].append(a)
        if mask_key is None:
            first = next((a for lst in self.anns.values() for a in lst), {})
            mask_key = next((k for k in self.MASK_KEYS if k in first), "segmentation")
        self.mask_key = mask_key

    def __len__(self) -> int:
        return len(self.images)

    def __getitem__(self, i: int) -> dict:
        im = self.images[i]
        path = self.image_root / im["file_name"]
        img = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if img is None:
            raise MOTSFormatError("cannot read image", path)
        h, w = img.shape[:2]
        if (im.get("height", h), im.get("width", w)) != (h, w):
            raise MOTSFormatError(f"image is {h}x{w} but the JSON says {im['height']}x{im['width']}", path)
        masks, labels = [], []
        for a in self.anns[im["id"]]:
            if self.mask_key not in a:
                raise MOTSFormatError(f"annotation id {a.get('id')} has no {self.mask_key!r}", self.json_path)
            m = _ann_mask(a[self.mask_key], h, w, f"{self.json_path}: annotation id {a.get('id')}")
            if m.any():
                masks.append(m)
                labels.append(self.class_ids.index(self.cat_map[a["category_id"]]))
        masks = np.stack(masks) if masks else np.zeros((0, h, w), dtype=bool)
        sample = _sample(img, masks, np.asarray(labels, dtype=np.int64),
                         {"source": str(self.json_path), "image_id": im["id"], "orig_size": (h, w),
                          "index": i, "image": str(path)})
        return self.transform(sample) if self.transform else sample


def collate(samples: list[dict], size_divisor: int = 32) -> dict:
    """Pad images (bottom/right, zeros) and masks to one size divisible by `size_divisor`.

    Returns images uint8 (B, 3, Hp, Wp), masks (list of bool (N_i, Hp, Wp)), labels (list),
    sizes (list of (h, w) before padding), meta (list).
    """
    hs = [int(s["image"].shape[1]) for s in samples]
    ws = [int(s["image"].shape[2]) for s in samples]
    hp = -(-max(hs) // size_divisor) * size_divisor
    wp = -(-max(ws) // size_divisor) * size_divisor
    images = torch.zeros((len(samples), 3, hp, wp), dtype=torch.uint8)
    masks = []
    for k, s in enumerate(samples):
        h, w = hs[k], ws[k]
        images[k, :, :h, :w] = s["image"].as_subclass(torch.Tensor)
        m = torch.zeros((len(s["masks"]), hp, wp), dtype=torch.bool)
        m[:, :h, :w] = s["masks"].as_subclass(torch.Tensor).bool()
        masks.append(m)
    return {"images": images, "masks": masks, "labels": [s["labels"] for s in samples],
            "sizes": list(zip(hs, ws)), "meta": [s["meta"] for s in samples]}
