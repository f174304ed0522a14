"""The MOTS pipeline: segment -> embed -> associate, one frame at a time.

`MOTSPipeline.step(image, frame)` is what a robot's loop calls: one BGR frame and its index
in, the frame's tracks out. The segmenter and the embedder are anything that has the
methods of the `Segmenter` / `Embedder` protocols below. Every stage is timed (the paper's
Table 2 rows: segmentation, clustering (Spatial Embeddings), point clouds, embedding network,
association). Running the
pipeline over files (sources, outputs, run records) is motskit.app.track's job.
"""

from __future__ import annotations

import time
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Protocol, runtime_checkable

import numpy as np

from motskit.data.classes import CAR, PEDESTRIAN
from motskit.data.containers import Detections

WEIGHTS_DIR = Path(__file__).resolve().parent / "weights"

@runtime_checkable
class Segmenter(Protocol):
    """What the pipeline needs of a segmenter (motskit.models.load_segmenter returns one)."""

    def predict(self, images_bgr: list[np.ndarray], min_score: float = 0.0) -> list[Detections]: ...


@runtime_checkable
class Embedder(Protocol):
    """What the pipeline needs of an embedder (motskit.models.pointtrack.Embedder is one):
    reset(seed) at the start of a sequence, point_clouds + embed_clouds per frame (two
    calls, so the two stages are timed apart)."""

    def reset(self, seed: int | None = None) -> None: ...

    def point_clouds(self, image_bgr: np.ndarray, dets: Detections) -> Any: ...

    def embed_clouds(self, clouds: Any) -> np.ndarray: ...


@dataclass
class PipelineConfig:
    """segmenter / embedder: checkpoint paths, model zoo names (`motskit weights list`), or
    "bundled" for the weights shipped in motskit/weights; embedder None = geometry-only
    tracking. tracker: preset name or YAML."""

    segmenter: str = "bundled"
    embedder: str | None = "bundled"
    tracker: str = "default"
    device: str = "cpu"
    seed: int = 0
    # segmentations below this score are not tracked; 0.4 chosen for the bundled segmenter on its
    # held-out synthetic val split (mean HOTA 43.3 / 43.8 / 42.8 at 0.3 / 0.4 / 0.5; the
    # checkpoint before it: 40.6 / 41.9 / 39.8)
    min_score: float = field(default=0.4, metadata={"bounds": (0.0, 1.0)})
    # allow a full unpickle of the embedder checkpoint (only for files you trust)
    trust: bool = False


def bundled_weights(kind: Literal["solov2", "pointtrack"]) -> Path:
    """The checkpoint shipped in motskit/weights for 'solov2' or 'pointtrack'."""
    files = sorted(WEIGHTS_DIR.glob(f"{kind}_*.pt"))
    if not files:
        raise FileNotFoundError(f"no bundled {kind} checkpoint in {WEIGHTS_DIR}")
    return files[0]


class StageTimer:
    """Wall-clock per stage, synchronising CUDA so GPU work is charged to its stage.
    keep_samples: keep every duration in `times` (for benchmarks); False keeps running sums
    only, so a long run's memory does not grow (the pipeline's own timer)."""

    def __init__(self, device: str = "cpu", keep_samples: bool = True):
        self.sync = str(device).startswith("cuda")
        self.keep = keep_samples
        self.times: dict[str, list[float]] = defaultdict(list)
        self._sums: dict[str, list[float]] = defaultdict(lambda: [0, 0.0, 0.0])  # n, sum, sum of squares

    def _now(self) -> float:
        if self.sync:
            import torch

            torch.cuda.synchronize()
        return time.perf_counter()

    def start(self) -> float:
        return self._now()

    def stop(self, stage: str, t0: float, minus: float = 0.0) -> float:
        """Charge the time since t0 (less `minus` seconds, charged elsewhere) to stage; returns now."""
        t1 = self._now()
        self.add(stage, t1 - t0 - minus)
        return t1

    def add(self, stage: str, dt: float) -> None:
        """Charge dt seconds to stage."""
        if self.keep:
            self.times[stage].append(dt)
        acc = self._sums[stage]
        acc[0] += 1
        acc[1] += dt
        acc[2] += dt * dt

    def summary(self) -> dict[str, dict[str, float]]:
        out = {}
        for k, (n, s1, s2) in self._sums.items():
            if self.keep:
                a = np.asarray(self.times[k]) * 1000.0
                out[k] = {"mean_ms": float(a.mean()), "std_ms": float(a.std()), "n": len(a)}
            else:
                mean = s1 / n
                out[k] = {"mean_ms": 1000.0 * mean, "std_ms": 1000.0 * float(np.sqrt(max(s2 / n - mean * mean, 0.0))),
                          "n": int(n)}
        return out


def load_models(cfg: PipelineConfig):
    """(segmenter, embedder or None) of a PipelineConfig."""
    from motskit.app.checkpoints import load_embedder, load_pipeline_segmenter

    segmenter = load_pipeline_segmenter(cfg.segmenter, cfg.device)
    embedder = None
    if cfg.embedder:
        embedder = load_embedder(cfg.embedder, cfg.device, trust=cfg.trust)
    return segmenter, embedder


class MOTSPipeline:
    """Segmenter + optional embedder + tracker, with per-stage timings."""

    def __init__(self, segmenter: Segmenter, tracker, embedder: Embedder | None = None, device: str = "cpu",
                 seed: int = 0, min_score: float = 0.0):
        if not isinstance(segmenter, Segmenter):
            raise TypeError(f"segmenter {type(segmenter).__name__} has no predict(images, min_score)")
        if embedder is not None and not isinstance(embedder, Embedder):
            raise TypeError(f"embedder {type(embedder).__name__} lacks reset / point_clouds / embed_clouds")
        self.segmenter = segmenter
        self.tracker = tracker
        self.embedder = embedder
        self.device = device
        self.seed = seed
        self.min_score = min_score
        self.timer = StageTimer(device, keep_samples=False)  # running sums: memory does not grow

    @classmethod
    def from_config(cls, cfg: PipelineConfig) -> "MOTSPipeline":
        from motskit.tracking import Tracker, load_tracker_config

        tracker = Tracker(load_tracker_config(cfg.tracker))
        segmenter, embedder = load_models(cfg)
        return cls(segmenter, tracker, embedder, device=cfg.device, seed=cfg.seed, min_score=cfg.min_score)

    def reset(self) -> None:
        """Start a new sequence: fresh track state and a re-seeded point sampler."""
        self.tracker.reset()
        if self.embedder is not None:
            self.embedder.reset(self.seed)

    def step(self, image_bgr: np.ndarray, frame: int | None = None) -> Detections:
        """One frame in (frame: its index in the sequence; None = the previous one + 1), the
        frame's tracks (ids set, disjoint masks) out."""
        t0 = self.timer.start()
        dets = self.segmenter.predict([image_bgr], min_score=self.min_score)[0]
        # sub-stages a segmenter times itself (Spatial Embeddings: clustering) are charged apart
        substages = dict(getattr(self.segmenter, "last_substages", None) or {})
        if (dets.height, dets.width) != tuple(image_bgr.shape[:2]):
            raise ValueError(f"frame {frame}: the segmenter's masks are {dets.height}x{dets.width}, the image "
                             f"{image_bgr.shape[0]}x{image_bgr.shape[1]}")
        dets = dets.select(np.isin(dets.classes, (CAR, PEDESTRIAN)) & (dets.scores >= self.min_score))
        t0 = self.timer.stop("segmentation", t0, minus=sum(substages.values()))
        for name, dt in substages.items():
            self.timer.add(name, dt)
        return tracking_stages(self.timer, t0, self.embedder, self.tracker, image_bgr, dets, frame)[0]


def tracking_stages(timer: StageTimer, t0: float, embedder: Embedder | None, tracker, image_bgr: np.ndarray,
                    dets: Detections, frame: int | None = None):
    """Point clouds -> embedding -> association of one frame's detections, each charged to its
    stage from t0 on (the pipeline's step; benchmarks time the same way) -> (tracks, clouds or None)."""
    clouds = None
    if embedder is not None and len(dets):
        clouds = embedder.point_clouds(image_bgr, dets)
        t0 = timer.stop("point_clouds", t0)
        dets.embeddings = embedder.embed_clouds(clouds)
        t0 = timer.stop("embedding", t0)
    tracks = tracker.update(dets, frame=frame)
    timer.stop("association", t0)
    return tracks, clouds


def format_timings(timings: dict) -> str:
    rows = ["stage            mean ms   std ms      n"]
    total = 0.0
    for k in ("segmentation", "clustering", "point_clouds", "embedding", "association"):
        if k in timings:
            v = timings[k]
            total += v["mean_ms"]
            rows.append(f"{k:<15}{v['mean_ms']:>9.2f}{v['std_ms']:>9.2f}{v['n']:>7d}")
    rows.append(f"{'overall':<15}{total:>9.2f}")
    return "\n".join(rows)
