"""The MOTS pipeline: segment -> embed -> associate, one frame at a time.

`MOTSPipeline.step(image)` is what a robot's loop calls; `track_source` runs it over a video,
an image folder or a KITTI MOTS sequence and writes KITTI MOTS txt. Every stage is timed
(the paper's Table 2 rows: segmentation, point clouds, embedding network, association).
"""

from __future__ import annotations

import json
import os
import time
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from motskit.data.classes import CAR, PEDESTRIAN
from motskit.config import to_dict
from motskit.data import kitti_mots as km
from motskit.data.containers import Detections
from motskit.runinfo import write_run_record
from motskit.sources import count_frames, iter_frames

WEIGHTS_DIR = Path(__file__).resolve().parent / "weights"


@dataclass
class PipelineConfig:
    """segmenter / embedder: checkpoint paths, or "bundled" for the weights shipped in
    motskit/weights; embedder None = geometry-only tracking. tracker: preset name or YAML."""

    segmenter: str = "bundled"
    embedder: str | None = "bundled"
    tracker: str = "default"
    device: str = "cpu"
    seed: int = 0
    # segmentations below this score are not tracked; 0.4 chosen for the bundled segmenter on its
    # held-out synthetic val split (mean HOTA 43.3 / 43.8 / 42.8 at 0.3 / 0.4 / 0.5; the
    # checkpoint before it: 40.6 / 41.9 / 39.8)
    min_score: float = 0.4


def bundled_weights(kind: str) -> Path:
    """The checkpoint shipped in motskit/weights for 'solov2' or 'pointtrack'."""
    files = sorted(WEIGHTS_DIR.glob(f"{kind}_*.pt"))
    if not files:
        raise FileNotFoundError(f"no bundled {kind} checkpoint in {WEIGHTS_DIR}")
    return files[0]


class StageTimer:
    """Wall-clock per stage, synchronising CUDA so GPU work is charged to its stage."""

    def __init__(self, device: str = "cpu"):
        self.sync = str(device).startswith("cuda")
        self.times: dict[str, list[float]] = defaultdict(list)

    def _now(self) -> float:
        if self.sync:
            import torch

            torch.cuda.synchronize()
        return time.perf_counter()

    def start(self) -> float:
        return self._now()

    def stop(self, stage: str, t0: float) -> float:
        t1 = self._now()
        self.times[stage].append(t1 - t0)
        return t1

    def summary(self) -> dict[str, dict[str, float]]:
        out = {}
        for k, v in self.times.items():
            a = np.asarray(v) * 1000.0
            out[k] = {"mean_ms": float(a.mean()), "std_ms": float(a.std()), "n": len(a)}
        return out


class MOTSPipeline:
    """Segmenter + optional embedder + tracker, with per-stage timings."""

    def __init__(self, segmenter, tracker, embedder=None, device: str = "cpu", seed: int = 0,
                 min_score: float = 0.0):
        self.segmenter = segmenter
        self.tracker = tracker
        self.embedder = embedder
        self.device = device
        self.seed = seed
        self.min_score = min_score
        self.timer = StageTimer(device)

    @classmethod
    def from_config(cls, cfg: PipelineConfig) -> "MOTSPipeline":
        from motskit.models.solov2 import load_segmenter
        from motskit.tracking import Tracker, load_tracker_config

        seg_path = bundled_weights("solov2") if cfg.segmenter == "bundled" else Path(cfg.segmenter)
        segmenter = load_segmenter(seg_path, device=cfg.device)
        embedder = None
        if cfg.embedder:
            from motskit.models.pointtrack import load_embedder

            emb_path = bundled_weights("pointtrack") if cfg.embedder == "bundled" else Path(cfg.embedder)
            embedder = load_embedder(emb_path, device=cfg.device)
        tracker = Tracker(load_tracker_config(cfg.tracker))
        return cls(segmenter, tracker, embedder, device=cfg.device, seed=cfg.seed, min_score=cfg.min_score)

    def reset(self) -> None:
        """Start a new sequence: fresh track state and a re-seeded point sampler."""
        self.tracker.reset()
        if self.embedder is not None and hasattr(self.embedder, "reset"):
            self.embedder.reset(self.seed)

    def step(self, image_bgr: np.ndarray) -> Detections:
        """One frame in, the frame's tracks (ids set, disjoint masks) out."""
        t0 = self.timer.start()
        dets = self.segmenter.predict([image_bgr], min_score=self.min_score)[0]
        dets = dets.select(np.isin(dets.classes, (CAR, PEDESTRIAN)) & (dets.scores >= self.min_score))
        t0 = self.timer.stop("segmentation", t0)
        if self.embedder is not None and len(dets):
            if hasattr(self.embedder, "point_clouds"):
                clouds = self.embedder.point_clouds(image_bgr, dets)
                t0 = self.timer.stop("point_clouds", t0)
                dets.embeddings = self.embedder.embed_clouds(clouds)
                t0 = self.timer.stop("embedding", t0)
            else:
                dets.embeddings = self.embedder.embed(image_bgr, dets)
                t0 = self.timer.stop("embedding", t0)
        tracks = self.tracker.update(dets)
        self.timer.stop("association", t0)
        return tracks


def draw_tracks(image_bgr: np.ndarray, tracks: Detections, alpha: float = 0.5) -> np.ndarray:
    """Overlay masks coloured by track id, with contours and id labels."""
    import cv2

    out = image_bgr.copy()
    if len(tracks) == 0:
        return out
    bm = tracks.get_bitmaps()
    for k in range(len(tracks)):
        tid = int(tracks.ids[k])
        rng = np.random.default_rng(tid)
        colour = rng.integers(60, 256, 3)
        m = bm[k]
        out[m] = (out[m] * (1 - alpha) + colour * alpha).astype(np.uint8)
        contours, _ = cv2.findContours(m.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        cv2.drawContours(out, contours, -1, tuple(int(c) for c in colour), 1)
        x0, y0 = int(tracks.boxes[k][0]), int(tracks.boxes[k][1])
        cv2.putText(out, str(tid), (x0, max(10, y0 - 2)), cv2.FONT_HERSHEY_SIMPLEX, 0.4,
                    (255, 255, 255), 1, cv2.LINE_AA)
    return out


# ---- running over sources ------------------------------------------------------------


def is_kitti_root(path: Path) -> bool:
    return (path / "training" / "image_02").is_dir() or (path / "image_02").is_dir()


def track_one(pipe: MOTSPipeline, source, out_txt: Path, video_out: Path | None = None,
              max_frames: int | None = None, progress: bool = True, desc: str = "") -> int:
    """Track one video / image folder into a KITTI MOTS txt. Returns frames processed."""
    import cv2
    from tqdm import tqdm

    pipe.reset()
    frames = {}
    writer = None
    tmp_video = None
    total = count_frames(source)
    if max_frames is not None and total is not None:
        total = min(total, max_frames)
    n = 0
    try:
        for t, img in tqdm(iter_frames(source, max_frames), total=total, desc=desc or str(source),
                           unit="frame", disable=not progress):
            tracks = pipe.step(img)
            frames[t] = tracks
            n += 1
            if video_out is not None:
                if writer is None:
                    tmp_video = video_out.with_name(video_out.stem + ".partial" + video_out.suffix)
                    # mp4v needs even sizes; pad (never crop) odd ones, e.g. KITTI's 375 rows.
                    vh, vw = img.shape[0] + img.shape[0] % 2, img.shape[1] + img.shape[1] % 2
                    writer = cv2.VideoWriter(str(tmp_video), cv2.VideoWriter_fourcc(*"mp4v"), 10, (vw, vh))
                frame = draw_tracks(img, tracks)
                writer.write(cv2.copyMakeBorder(frame, 0, vh - frame.shape[0], 0, vw - frame.shape[1],
                                                cv2.BORDER_CONSTANT))
    except BaseException:
        if writer is not None:
            writer.release()
            tmp_video.unlink(missing_ok=True)  # no partial overlay left behind as if complete
        raise
    if writer is not None:
        writer.release()
    km.write_txt(out_txt, frames)
    if tmp_video is not None:
        os.replace(tmp_video, video_out)
    return n


def run_tracking(cfg: PipelineConfig, source, out_dir, sequences=None, max_frames=None,
                 video: bool = True, progress: bool = True) -> dict:
    """Track a video, an image folder, or every sequence of a KITTI MOTS root."""
    source = Path(source)
    if not source.exists():
        raise FileNotFoundError(f"{source}: no such video, image folder or KITTI MOTS root")
    out_dir = Path(out_dir)
    pipe = MOTSPipeline.from_config(cfg)
    out_dir.mkdir(parents=True, exist_ok=True)
    jobs = []
    if source.is_dir() and is_kitti_root(source):
        layout = km.KittiMOTSLayout(source)
        seqs = sequences or sorted(p.name for p in layout.image_dir.iterdir() if p.is_dir())
        for s in seqs:
            d = layout.image_dir / s
            if not d.is_dir():
                raise FileNotFoundError(f"{d}: sequence {s} not found")
            jobs.append((s, d))
    else:
        jobs.append((source.stem if source.is_file() else source.name, source))
    counts = {}
    for name, src in jobs:
        counts[name] = track_one(pipe, src, out_dir / f"{name}.txt",
                                 (out_dir / f"{name}_overlay.mp4") if video else None,
                                 max_frames, progress, desc=name)
    timings = pipe.timer.summary()
    (out_dir / "timings.json").write_text(json.dumps(timings, indent=2))
    write_run_record(out_dir, config={"pipeline": to_dict(cfg), "tracker": to_dict(pipe.tracker.config)},
                     seed=cfg.seed, extra={"frames": counts, "source": str(source)})
    return {"frames": counts, "timings": timings}


def format_timings(timings: dict) -> str:
    rows = ["stage            mean ms   std ms      n"]
    total = 0.0
    for k in ("segmentation", "point_clouds", "embedding", "association"):
        if k in timings:
            v = timings[k]
            total += v["mean_ms"]
            rows.append(f"{k:<15}{v['mean_ms']:>9.2f}{v['std_ms']:>9.2f}{v['n']:>7d}")
    rows.append(f"{'overall':<15}{total:>9.2f}")
    return "\n".join(rows)


