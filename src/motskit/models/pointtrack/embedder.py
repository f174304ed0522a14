"""The embedder: point clouds + embedding network, loaded from a checkpoint.

    emb = load_embedder("pointtrack_car_ped.pt", device="cpu")
    emb.reset(seed=0)                       # at the start of every sequence
    dets.embeddings = emb.embed(image_bgr, dets)   # (N, 32) float32

Sampling uses one torch.Generator per sequence (`reset`), so the same sequence with the
same seed gives the same embeddings. Detections that hold only RLEs are read without
decoding them to bitmaps (pointcloud.RLEMasks; same points as from the bitmaps). Checkpoints hold the weights, the full
EmbedderConfig, the class list and the motskit version (see `save_checkpoint`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

import motskit
from motskit import config as cfgmod
from motskit.data.classes import class_id
from motskit.data.containers import Detections
from motskit.models.pointtrack.config import EmbedderConfig, PointCloudConfig, cpu_points
from motskit.models.pointtrack.network import EmbeddingModel
from motskit.models.pointtrack.pointcloud import RLEMasks, build_point_clouds

CKPT_FORMAT = "motskit.pointtrack.v1"


class Embedder:
    """Embeds the instances of a frame. points: the point cloud config used at inference
    (any point count works with the global pools)."""

    def __init__(self, model: EmbeddingModel, cfg: EmbedderConfig, device="cpu", points: PointCloudConfig | None = None,
                 seed: int = 0, chunk: int = 64):
        self.device = torch.device(device)
        self.model = model.to(self.device).eval()
        self.cfg = cfg
        self.points = points or cfg.points
        self.chunk = chunk
        self.seed = seed
        self.generator = torch.Generator(device=self.device)
        self.reset(seed)

    @property
    def dim(self) -> int:
        return self.model.emb_dim

    def reset(self, seed: int | None = None) -> None:
        """Restart the sampling generator (call at the start of each sequence)."""
        if seed is not None:
            self.seed = int(seed)
        self.generator.manual_seed(self.seed)

    @torch.no_grad()
    def embed_tensors(self, image: torch.Tensor, masks: torch.Tensor, classes: torch.Tensor,
                      boxes: torch.Tensor | None = None) -> torch.Tensor:
        """image (H, W, 3) BGR, masks (N, H, W) bool (or an RLEMasks), classes (N,) on the device -> (N, D)."""
        n = masks.shape[0]
        if n == 0:
            return torch.zeros((0, self.dim), device=self.device)
        out = []
        for s in range(0, n, self.chunk):
            sel = torch.arange(s, min(n, s + self.chunk), device=self.device)
            pc = build_point_clouds(image, masks, classes, self.points, self.generator, select=sel, boxes=boxes)
            out.append(self.model(pc.fg, pc.env, pc.box, classes[sel]))
        return torch.cat(out)

    def _frame(self, image_bgr, dets: Detections):
        """Image, masks (the bitmaps if the detections have them, else their RLEs read
        without decoding), classes and (from the RLEs) boxes, on the device."""
        img = image_bgr if isinstance(image_bgr, torch.Tensor) else torch.from_numpy(np.ascontiguousarray(image_bgr))
        img = img.to(self.device)
        if dets.bitmaps is not None:
            masks = torch.from_numpy(np.ascontiguousarray(dets.bitmaps)).to(self.device)
        else:
            masks = RLEMasks(dets.rles, (dets.height, dets.width), self.device)
        classes = torch.from_numpy(dets.classes).to(self.device)
        boxes = torch.from_numpy(dets.boxes.astype(np.int64)).to(self.device) if dets.rles is not None else None
        return img, masks, classes, boxes

    def point_clouds(self, image_bgr, dets: Detections):
        """The frame's point clouds (for per-stage timing); feed them to `embed_clouds`."""
        if image_bgr.shape[:2] != (dets.height, dets.width):
            raise ValueError(f"image size {tuple(image_bgr.shape[:2])} != detections' {(dets.height, dets.width)}")
        if len(dets) == 0:
            return None
        img, masks, classes, boxes = self._frame(image_bgr, dets)
        pc = build_point_clouds(img, masks, classes, self.points, self.generator, boxes=boxes)
        return pc, classes

    @torch.no_grad()
    def embed_clouds(self, clouds) -> np.ndarray:
        if clouds is None:
            return np.zeros((0, self.dim), dtype=np.float32)
        pc, classes = clouds
        out = [self.model(pc.fg[s:s + self.chunk], pc.env[s:s + self.chunk], pc.box[s:s + self.chunk],
                          classes[s:s + self.chunk]) for s in range(0, len(pc), self.chunk)]
        return torch.cat(out).cpu().numpy().astype(np.float32)

    def embed(self, image_bgr, dets: Detections) -> np.ndarray:
        """image_bgr: (H, W, 3) uint8 numpy (or a tensor already on the device); dets: the
        frame's instances -> (N, D) float32 embeddings."""
        if image_bgr.shape[:2] != (dets.height, dets.width):
            raise ValueError(f"image size {tuple(image_bgr.shape[:2])} != detections' {(dets.height, dets.width)}")
        if len(dets) == 0:
            return np.zeros((0, self.dim), dtype=np.float32)
        return self.embed_tensors(*self._frame(image_bgr, dets)).cpu().numpy().astype(np.float32)


def save_checkpoint(path, model: EmbeddingModel, cfg: EmbedderConfig, extra: dict | None = None) -> Path:
    """Weights + full config + class list + motskit version; written atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    state = {k: v.detach().cpu() for k, v in model.state_dict().items()}
    ckpt = {
        "format": CKPT_FORMAT,
        "motskit_version": motskit.__version__,
        "config": cfgmod.to_dict(cfg),
        "classes": list(cfg.classes),
        "class_ids": list(model.class_ids),
        "state_dict": state,
    }
    if extra:
        ckpt.update(extra)
    from motskit.fileio import atomic_write

    with atomic_write(path) as tmp:
        torch.save(ckpt, tmp)
    return path


def read_checkpoint(path, trust: bool = False) -> dict:
    """Read a motskit PointTrack checkpoint. Only tensors and plain data are unpickled
    (torch.load weights_only=True): a file that needs more is refused, since unpickling it
    could run any code. trust=True allows a full unpickle (for files you trust), with a warning."""
    from motskit.fileio import torch_load

    path = Path(path)
    ckpt = torch_load(path, "embedder checkpoint", trust=trust)
    if not isinstance(ckpt, dict) or ckpt.get("format") != CKPT_FORMAT:
        raise ValueError(f"{path}: not a motskit PointTrack checkpoint (format {ckpt.get('format') if isinstance(ckpt, dict) else type(ckpt)})")
    return ckpt


def build_model(cfg: EmbedderConfig) -> EmbeddingModel:
    return EmbeddingModel(cfg, [class_id(c) for c in cfg.classes])


def load_embedder(ckpt_path, device="cpu", points: PointCloudConfig | str | None = "auto", seed: int = 0,
                  trust: bool = False) -> Embedder:
    """Checkpoint -> Embedder on `device`. points: 'auto' (CPU: the CPU default counts of
    config.cpu_points(), at most the trained counts; GPU: the trained counts), None (the
    trained counts) or a PointCloudConfig. trust: see `read_checkpoint`."""
    ckpt = read_checkpoint(ckpt_path, trust=trust)
    cfg = cfgmod.from_dict(EmbedderConfig, ckpt["config"], f"{ckpt_path}: config")
    model = build_model(cfg)
    try:
        model.load_state_dict(ckpt["state_dict"])
    except RuntimeError as e:
        raise ValueError(f"{ckpt_path}: weights do not match the config: {e}") from None
    dev = torch.device(device)
    if isinstance(points, str):
        if points != "auto":
            raise ValueError(f"points must be 'auto', None or a PointCloudConfig, got {points!r}")
        if dev.type == "cpu" and cfg.points.layout != "pointtrack":  # exact PointTrack inputs keep 1000 + 500
            c = cpu_points()
            points = cfgmod.from_dict(PointCloudConfig, {**cfgmod.to_dict(cfg.points),
                                                         "n_fg": min(c.n_fg, cfg.points.n_fg),
                                                         "n_env": min(c.n_env, cfg.points.n_env)})
        else:
            points = None
    return Embedder(model, cfg, dev, points, seed)
