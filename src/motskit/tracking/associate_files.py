"""Track from detection files: one KITTI MOTS txt per sequence in (id column ignored,
optional 7th column = score), one valid, disjoint KITTI MOTS txt per sequence out."""

from __future__ import annotations

import time
from pathlib import Path

import cv2
import numpy as np

from motskit.data import kitti_mots
from motskit.data.containers import Sequence
from motskit.data.errors import MOTSFormatError
from motskit.tracking.config import TrackerConfig
from motskit.tracking.stitch import stitch
from motskit.tracking.tracker import Tracker


def track_sequence(seq: Sequence, config: TrackerConfig, embed=None, offline: bool = True) -> dict:
    """Run a fresh Tracker over every frame of `seq`; returns {frame: Detections with ids}.

    embed: optional callable (frame index, Detections) -> (N, D) embeddings.
    offline: then stitch the tracks (motskit.tracking.stitch; on for the classes whose
    stitch_max_gap > 0), since the whole sequence is at hand.
    """
    tracker = Tracker(config)
    out = {}
    for t in range(seq.num_frames):
        det = seq.frame(t)
        if embed is not None and len(det):
            det.embeddings = np.asarray(embed(t, det), dtype=np.float32)
        res = tracker.update(det, frame=t)
        if len(res):
            out[t] = res
    if offline:
        out = stitch(out, config, seq.num_frames)
    return out


def _image_finder(images: Path):
    """DIR/<seq>/<frame>.png, or a KITTI MOTS root (training/image_02/<seq>/...)."""
    images = Path(images)
    if not images.is_dir():
        raise FileNotFoundError(f"{images}: image folder not found")

    def find(seq: str, t: int) -> Path:
        for base in (images / seq, images / "training" / "image_02" / seq, images / "image_02" / seq):
            for ext in (".png", ".jpg", ".jpeg"):
                p = base / f"{t:06d}{ext}"
                if p.exists():
                    return p
        raise MOTSFormatError(f"no image for frame {t} of sequence {seq}", images, frame=t)

    return find


def load_embedder(ckpt, device: str = "cpu"):
    """The PointTrack embedder of motskit.models.pointtrack (load_embedder(ckpt, device))."""
    try:
        from motskit.models.pointtrack import load_embedder as _load
    except ImportError as e:
        raise ValueError(
            "--embedder needs motskit.models.pointtrack.load_embedder, which is not available "
            f"in this install ({e}); run without --images/--embedder for geometry-only tracking"
        ) from None
    return _load(ckpt, device)


def associate_dir(
    det_dir,
    out_dir,
    config: TrackerConfig,
    images=None,
    embedder=None,
    progress: bool = True,
    seed: int = 0,
    offline: bool = True,
) -> dict:
    """Track every *.txt in det_dir into out_dir/<same name>. Returns per-sequence stats.

    images + embedder (an object with .embed(image_bgr, dets) -> (N, D)) enable appearance;
    an embedder with .reset(seed) is re-seeded at the start of every sequence, so each
    sequence's output does not depend on which sequences ran before it. offline: stitch the
    tracks after tracking (see track_sequence).
    Outputs are written atomically; nothing is written for a sequence whose input is bad.
    """
    det_dir, out_dir = Path(det_dir), Path(out_dir)
    if not det_dir.is_dir():
        raise FileNotFoundError(f"{det_dir}: detections folder not found")
    files = sorted(det_dir.glob("*.txt"))
    if not files:
        raise ValueError(f"{det_dir}: no *.txt detection files")
    if (images is None) != (embedder is None):
        raise ValueError("--images and --embedder go together")
    find = _image_finder(images) if images is not None else None
    # read (and validate) everything first, so bad input fails before any output exists
    seqs = [kitti_mots.read_txt(f, with_scores=True, ignore_ids=True) for f in files]
    out_dir.mkdir(parents=True, exist_ok=True)
    stats = {}
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover
        tqdm = None
    it = zip(files, seqs)
    if progress and tqdm is not None:
        it = tqdm(list(it), desc="associate", unit="seq")
    for f, seq in it:
        embed = None
        if find is not None:
            name = seq.name
            if hasattr(embedder, "reset"):
                embedder.reset(seed)

            def embed(t, det, name=name):
                p = find(name, t)
                img = cv2.imread(str(p), cv2.IMREAD_COLOR)
                if img is None:
                    raise MOTSFormatError("cannot read image", p, frame=t)
                if img.shape[:2] != (det.height, det.width):
                    raise MOTSFormatError(
                        f"image size {img.shape[0]}x{img.shape[1]} != detections' {det.height}x{det.width}",
                        p, frame=t)
                return embedder.embed(img, det)

        t0 = time.perf_counter()
        frames = track_sequence(seq, config, embed, offline)
        dt = time.perf_counter() - t0
        kitti_mots.write_txt(out_dir / f.name, frames)
        stats[f.stem] = {
            "frames": seq.num_frames,
            "detections": int(sum(len(d) for d in seq.frames.values())),
            "tracked_masks": int(sum(len(d) for d in frames.values())),
            "tracks": int(len({int(i) for d in frames.values() for i in d.ids})),
            "seconds": round(dt, 4),
            "seed": seed if embedder is not None else None,
        }
    return stats
