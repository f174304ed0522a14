"""`motskit track`: run the pipeline over sources and write the outputs while it runs.

Before any model is loaded or frame processed: the output folder is usable and writable,
the device exists, every source opens, decodes its first frame and knows its frame count
(a live camera or stream excepted). Then, per sequence, every frame's tracks are written
at once (KITTI MOTS txt, trajectories JSONL, box CSV, overlay video at the source's frame
rate, all as `.partial` files renamed when the sequence is complete) and released, so
memory does not grow with the length of the input. run.json records the config,
versions, seed, frames read / expected per sequence and any warning.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from motskit.app.checks import check_device, check_max_frames, check_output_dir, check_range
from motskit.app.outputs import BoxCsvSink, KittiTxtSink, TrajectorySink, disjoint_frame
from motskit.app.sources import FrameSource, is_live, open_source
from motskit.config import to_dict
from motskit.data import kitti_mots as km
from motskit.data.containers import Detections
from motskit.fileio import atomic_write_text
from motskit.pipeline import MOTSPipeline, PipelineConfig
from motskit.runinfo import write_run_record

OUTPUTS = ("txt", "trajectories", "boxes", "video")
DEFAULT_FPS = 10.0  # overlay rate when the source has none (image folders: KITTI's 10 Hz)


def draw_tracks(image_bgr: np.ndarray, tracks: Detections, alpha: float = 0.5) -> np.ndarray:
    """Overlay masks coloured by track id, with contours and id labels (work inside each
    mask's box only)."""
    import cv2

    out = image_bgr.copy()
    if len(tracks) == 0:
        return out
    bm = tracks.get_bitmaps()
    for k in range(len(tracks)):
        tid = int(tracks.ids[k])
        colour = np.random.default_rng(tid).integers(60, 256, 3)
        x0, y0, x1, y1 = (int(v) for v in tracks.boxes[k])
        if x1 <= x0 or y1 <= y0:
            continue
        m = bm[k, y0:y1, x0:x1]
        roi = out[y0:y1, x0:x1]
        roi[m] = (roi[m] * (1 - alpha) + colour * alpha).astype(np.uint8)
        contours, _ = cv2.findContours(np.ascontiguousarray(m, dtype=np.uint8), cv2.RETR_EXTERNAL,
                                       cv2.CHAIN_APPROX_SIMPLE, offset=(x0, y0))
        cv2.drawContours(out, contours, -1, tuple(int(c) for c in colour), 1)
        cv2.putText(out, str(tid), (x0, max(10, y0 - 2)), cv2.FONT_HERSHEY_SIMPLEX, 0.4,
                    (255, 255, 255), 1, cv2.LINE_AA)
    return out


class VideoSink:
    """The overlay video (mp4v) at the source's frame rate, written frame by frame."""

    def __init__(self, path, fps: float | None):
        self.path = Path(path)
        self.partial = self.path.with_name(self.path.stem + ".partial" + self.path.suffix)
        self.fps = float(fps) if fps else DEFAULT_FPS
        self.writer = None

    def write_image(self, img: np.ndarray, tracks: Detections) -> None:
        import cv2

        if self.writer is None:
            # mp4v needs even sizes; pad (never crop) odd ones, e.g. KITTI's 375 rows.
            self.vh, self.vw = img.shape[0] + img.shape[0] % 2, img.shape[1] + img.shape[1] % 2
            self.writer = cv2.VideoWriter(str(self.partial), cv2.VideoWriter_fourcc(*"mp4v"), self.fps,
                                          (self.vw, self.vh))
            if not self.writer.isOpened():
                raise ValueError(f"{self.path}: OpenCV cannot write an mp4v video here")
        frame = draw_tracks(img, tracks)
        self.writer.write(cv2.copyMakeBorder(frame, 0, self.vh - frame.shape[0], 0, self.vw - frame.shape[1],
                                             cv2.BORDER_CONSTANT))

    def close(self) -> None:
        if self.writer is not None:
            self.writer.release()
            self.writer = None

    def commit(self) -> Path | None:
        self.close()
        if self.partial.exists():
            os.replace(self.partial, self.path)
            return self.path
        return None


def track_one(pipe: MOTSPipeline, source, out_txt: Path, video_out: Path | None = None,
              max_frames: int | None = None, progress: bool = True, desc: str = "",
              trajectories: Path | None = None, boxes: Path | None = None,
              read_ahead: int = 2, predict_steps: int = 5) -> int:
    """Track one source (a FrameSource, or anything `open_source` takes) into a KITTI MOTS
    txt (+ optional overlay video, trajectories JSONL, box CSV), writing every frame as it
    is tracked. Returns frames processed."""
    from tqdm import tqdm

    src = source if isinstance(source, FrameSource) else open_source(source)
    max_frames = check_max_frames(max_frames)
    pipe.reset()
    sinks = [KittiTxtSink(out_txt)]
    if trajectories is not None:
        sinks.append(TrajectorySink(trajectories, predict_steps))
    if boxes is not None:
        sinks.append(BoxCsvSink(boxes))
    video = VideoSink(video_out, src.fps) if video_out is not None else None
    n = 0
    try:
        for t, img in tqdm(src.frames(max_frames, read_ahead=read_ahead), total=src.total(max_frames),
                           desc=desc or src.name, unit="frame", disable=not progress):
            tracks = disjoint_frame(pipe.step(img, t), str(out_txt), t)
            for s in sinks:
                s.write(t, tracks, pipe.tracker)
            if video is not None:
                video.write_image(img, tracks)
            n += 1
            del tracks, img  # this frame's masks are written: nothing of it is kept
    except BaseException:
        for s in sinks:
            s.close()  # the .partial files stay: what was tracked, visibly unfinished
        if video is not None:
            video.close()
            video.partial.unlink(missing_ok=True)
        raise
    for s in sinks:
        s.commit()
    if video is not None:
        video.commit()
    return n


def is_kitti_root(path: Path) -> bool:
    return (path / "training" / "image_02").is_dir() or (path / "image_02").is_dir()


def plan_sources(source, sequences=None) -> list[FrameSource]:
    """Open (and so check) every source to be tracked: a video, an image folder, an image,
    a camera index, a stream URL, or the sequences of a KITTI MOTS root."""
    if is_live(source):
        return [open_source(source)]
    source = Path(source)
    if not source.exists():
        raise FileNotFoundError(f"{source}: no such video, image folder, KITTI MOTS root, camera index or stream URL")
    if source.is_dir() and is_kitti_root(source):
        layout = km.KittiMOTSLayout(source)
        seqs = sequences or sorted(p.name for p in layout.image_dir.iterdir() if p.is_dir())
        out = []
        for s in seqs:
            d = layout.image_dir / s
            if not d.is_dir():
                raise FileNotFoundError(f"{d}: sequence {s} not found")
            out.append(open_source(d, name=s))
        return out
    if sequences:
        raise ValueError("--sequences needs a KITTI MOTS root as the source")
    return [open_source(source)]


def run_tracking(cfg: PipelineConfig, source, out_dir, sequences=None, max_frames=None,
                 video: bool = True, progress: bool = True, outputs: tuple[str, ...] | None = None,
                 read_ahead: int = 2, log=print) -> dict:
    """Track a video, an image folder, a camera / stream, or every sequence of a KITTI MOTS
    root into out_dir (<name>.txt, <name>_trajectories.jsonl, <name>_boxes.csv,
    <name>_overlay.mp4, timings.json, run.json)."""
    from motskit.config import validate
    from motskit.tracking import Tracker, load_tracker_config

    outputs = tuple(outputs) if outputs is not None else (OUTPUTS if video else OUTPUTS[:3])
    bad = sorted(set(outputs) - set(OUTPUTS))
    if bad:
        raise ValueError(f"unknown output(s) {bad}; known: {list(OUTPUTS)}")
    # checks before work: options, output folder, device, sources; then the models
    check_range(cfg.min_score, 0.0, 1.0, "--min-score")
    validate(cfg, "track options")
    max_frames = check_max_frames(max_frames)
    check_device(cfg.device)
    tracker_cfg = load_tracker_config(cfg.tracker)
    if Path(out_dir).exists() and not Path(out_dir).is_dir():
        check_output_dir(out_dir)  # raises: an existing file is never replaced
    srcs = plan_sources(source, sequences)
    names = [s.name for s in srcs]
    if len(set(names)) != len(names):
        raise ValueError(f"two sources share an output name: {names}")
    out_dir = check_output_dir(out_dir)  # created (and a test file written) only now
    from motskit.pipeline import load_models

    segmenter, embedder = load_models(cfg)
    from motskit.app.checkpoints import resolve, synthetic_note

    note = synthetic_note({"segmenter": resolve(cfg.segmenter, "segmenter"),
                           "embedder": resolve(cfg.embedder, "embedder") if cfg.embedder else None},
                          trust=cfg.trust)
    if note:
        log(note)
    pipe = MOTSPipeline(segmenter, Tracker(tracker_cfg), embedder, device=cfg.device, seed=cfg.seed,
                        min_score=cfg.min_score)
    counts, per_seq, warnings = {}, {}, []
    for src in srcs:
        name = src.name
        counts[name] = track_one(
            pipe, src, out_dir / f"{name}.txt",
            (out_dir / f"{name}_overlay.mp4") if "video" in outputs else None,
            max_frames, progress, desc=name,
            trajectories=(out_dir / f"{name}_trajectories.jsonl") if "trajectories" in outputs else None,
            boxes=(out_dir / f"{name}_boxes.csv") if "boxes" in outputs else None,
            read_ahead=read_ahead)
        per_seq[name] = {"kind": src.kind, "source": src.spec, "frames_read": src.read,
                         "frames_expected": src.total(max_frames), "fps": src.fps,
                         "size": list(src.size)}
        warnings.extend(src.warnings)
    timings = pipe.timer.summary()
    atomic_write_text(out_dir / "timings.json", json.dumps(timings, indent=2))
    write_run_record(out_dir, config={"pipeline": to_dict(cfg), "tracker": to_dict(tracker_cfg)},
                     seed=cfg.seed, extra={"frames": counts, "sequences": per_seq, "source": str(source),
                                           "outputs": list(outputs), "max_frames": max_frames,
                                           "warnings": warnings})
    return {"frames": counts, "timings": timings, "warnings": warnings, "sequences": per_seq}

