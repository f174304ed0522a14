"""The Spatial Embeddings segmenter: branched ERFNet + clustering behind motskit's
Segmenter interface, and its checkpoints.

    seg = load_segmenter("se_car.pt", device="cpu")     # motskit.models.load_segmenter
    dets = seg.predict([image_bgr], min_score=0.0)
    raw = seg.network(seg.preprocess([image_bgr]))        # (B, 2 + n_sigma + classes, Hp, Wp)

Input: RGB in [0, 1] (BGR frame flipped, / 255), edge-padded on the right and bottom to
`config.pad_to` (or to the next multiple of 8); the raw map is cropped back to the image
before clustering. Checkpoint: {"kind": "spatial_embeddings", "model": state_dict,
"config": SEConfig dict, "classes": [...], "motskit_version": str, ...}.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

import motskit
from motskit.config import from_dict, to_dict
from motskit.data.classes import class_id
from motskit.data.containers import Detections
from motskit.models.spatial_embeddings.cluster import cluster
from motskit.models.spatial_embeddings.config import SEConfig
from motskit.models.spatial_embeddings.network import BranchedERFNet

KIND = "spatial_embeddings"


def padded_size(h: int, w: int, cfg: SEConfig) -> tuple[int, int]:
    """The network input size for an h x w image."""
    ph, pw = -(-h // 8) * 8, -(-w // 8) * 8
    if cfg.pad_to is not None:
        ph, pw = max(ph, cfg.pad_to[0]), max(pw, cfg.pad_to[1])
    return ph, pw


def preprocess_images(images, cfg: SEConfig, device="cpu") -> tuple[torch.Tensor, list[tuple[int, int]]]:
    """BGR uint8 frames (one array or a list, same size or not) -> ((B, 3, Hp, Wp) RGB in
    [0, 1], edge-padded right / bottom; the frames' (h, w))."""
    if isinstance(images, np.ndarray) and images.ndim == 3:
        images = [images]
    if len(images) == 0:
        raise ValueError("no images to preprocess")
    sizes = []
    for i, im in enumerate(images):
        a = np.asarray(im)
        if a.ndim != 3 or a.shape[2] != 3 or a.dtype != np.uint8:
            raise ValueError(f"image {i}: expected (H, W, 3) uint8 BGR, got {a.shape} {a.dtype}")
        sizes.append(a.shape[:2])
    ph = max(padded_size(h, w, cfg)[0] for h, w in sizes)
    pw = max(padded_size(h, w, cfg)[1] for h, w in sizes)
    out = []
    for im, (h, w) in zip(images, sizes):
        x = torch.from_numpy(np.ascontiguousarray(im[:, :, ::-1])).to(device).permute(2, 0, 1).float() / 255.0
        out.append(F.pad(x[None], (0, pw - w, 0, ph - h), mode="replicate")[0])
    return torch.stack(out), sizes


def instances_to_detections(maps: list[tuple[torch.Tensor, torch.Tensor]], classes: tuple[str, ...],
                            min_score: float = 0.0, disjoint: bool = True) -> Detections:
    """Per class (instance map (h, w), scores) -> one Detections (bitmaps), by descending
    score. Instances of one class are disjoint by construction; classes may overlap unless
    disjoint (then a pixel goes to the higher-scoring instance)."""
    h, w = maps[0][0].shape
    masks, cls, scs = [], [], []
    for c, (imap, scores) in zip(classes, maps):
        keep = (scores >= min_score).nonzero().reshape(-1)
        if keep.numel() == 0:
            continue
        ids = keep + 1
        m = imap[None] == ids.to(imap.device)[:, None, None]
        masks.append(m.cpu().numpy())
        cls += [class_id(c)] * int(keep.numel())
        scs.append(scores[keep].cpu().numpy())
    if not masks:
        return Detections.empty(h, w)
    bm = np.concatenate(masks)
    sc = np.concatenate(scs).astype(np.float32)
    order = np.argsort(-sc, kind="stable")
    det = Detections.from_bitmaps(bm[order], np.asarray(cls, dtype=np.int64)[order], sc[order])
    if disjoint and len(classes) > 1:
        det = det.disjoint()
    return det


class SESegmenter:
    """Spatial Embeddings behind the Segmenter interface. `.network` is the nn.Module."""

    kind = KIND

    def __init__(self, network: BranchedERFNet, config: SEConfig, device="cpu"):
        self.config = config
        self.network = network.to(device).eval()
        # seconds of the last predict() spent clustering: the pipeline reports it as its own
        # stage, apart from segmentation (the paper's Table 2)
        self.last_substages: dict[str, float] = {}

    @property
    def classes(self) -> tuple[str, ...]:
        return tuple(self.config.classes)

    @property
    def device(self) -> torch.device:
        return next(self.network.parameters()).device

    def preprocess(self, images_bgr) -> torch.Tensor:
        return preprocess_images(images_bgr, self.config, self.device)[0]

    @torch.no_grad()
    def raw(self, images_bgr) -> list[torch.Tensor]:
        """The network's raw maps, cropped to each frame: (2 + n_sigma + classes, h, w) each."""
        batch, sizes = preprocess_images(images_bgr, self.config, self.device)
        out = self.network(batch)
        return [out[b, :, :h, :w] for b, (h, w) in enumerate(sizes)]

    def cluster(self, raw: torch.Tensor) -> list[tuple[torch.Tensor, torch.Tensor]]:
        c = self.config
        return [cluster(raw, c.n_sigma, c.threshold, c.min_pixel, seed_channel=k) for k in range(len(c.classes))]

    @torch.no_grad()
    def predict(self, images_bgr, min_score: float = 0.0, disjoint: bool = True) -> list[Detections]:
        """BGR uint8 frames -> one Detections per frame (bitmaps at the frame size, scores =
        the seed values; instances below min_score dropped)."""
        was = self.network.training
        self.network.eval()
        try:
            raws = self.raw(images_bgr)
            if self.device.type == "cuda":
                torch.cuda.synchronize(self.device)  # the network's queued work is not clustering
            t0 = time.perf_counter()
            clustered = [self.cluster(r) for r in raws]
            self.last_substages = {"clustering": time.perf_counter() - t0}
            return [instances_to_detections(c, self.classes, min_score, disjoint) for c in clustered]
        finally:
            self.network.train(was)


def save_se_checkpoint(network: BranchedERFNet, config: SEConfig, path, **extra) -> Path:
    """Weights + config + class list + version, written atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    ckpt = {"kind": KIND, "model": {k: v.detach().cpu() for k, v in network.state_dict().items()},
            "config": to_dict(config), "classes": list(config.classes), "motskit_version": motskit.__version__,
            **extra}
    tmp = path.with_name(path.name + ".tmp")
    torch.save(ckpt, tmp)
    os.replace(tmp, path)
    return path


def build_network(config: SEConfig) -> BranchedERFNet:
    return BranchedERFNet(config.outputs)


def load_se_segmenter(path, device="cpu", config_overrides: dict | None = None) -> SESegmenter:
    """A motskit Spatial Embeddings checkpoint -> SESegmenter on `device` (strict)."""
    path = Path(path)
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # noqa: BLE001
        raise ValueError(f"{path}: not a readable torch checkpoint ({e.__class__.__name__}: {e})") from None
    if not isinstance(ckpt, dict) or ckpt.get("kind") != KIND or "model" not in ckpt or "config" not in ckpt:
        raise ValueError(f"{path}: not a motskit Spatial Embeddings checkpoint")
    data = dict(ckpt["config"])
    if config_overrides:
        data.update(config_overrides)
    cfg = from_dict(SEConfig, data, f"{path}: config")
    net = build_network(cfg)
    try:
        net.load_state_dict(ckpt["model"], strict=True)
    except RuntimeError as e:
        raise ValueError(f"{path}: weights do not match the config: {str(e)[:500]}") from None
    return SESegmenter(net, cfg, device)
