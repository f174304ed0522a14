"""Frame sources: a video file, a folder of images, or one sequence of a KITTI MOTS root."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from motskit.data.errors import MOTSFormatError

IMAGE_EXT = (".png", ".jpg", ".jpeg", ".bmp")
VIDEO_EXT = (".mp4", ".avi", ".mov", ".mkv", ".webm", ".m4v")


def count_frames(source) -> int | None:
    p = Path(source)
    if p.is_dir():
        return len(_image_files(p))
    cap = cv2.VideoCapture(str(p))
    n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) if cap.isOpened() else 0
    cap.release()
    return n or None


def _image_files(folder: Path) -> list[Path]:
    return sorted(f for f in folder.iterdir() if f.suffix.lower() in IMAGE_EXT)


def iter_frames(source, max_frames: int | None = None) -> Iterator[tuple[int, np.ndarray]]:
    """Yield (frame_index, BGR uint8 image). Image folders use the file order (and the
    number in the name when every name is a number, as in KITTI)."""
    p = Path(source)
    if not p.exists():
        raise FileNotFoundError(f"{p}: no such video or image folder")
    if p.is_dir():
        files = _image_files(p)
        if not files:
            raise MOTSFormatError("no images (.png/.jpg) in folder", p)
        numbered = all(f.stem.isdigit() for f in files)
        for k, f in enumerate(files[:max_frames] if max_frames else files):
            img = cv2.imread(str(f), cv2.IMREAD_COLOR)
            if img is None:
                raise MOTSFormatError("cannot decode image", f)
            yield (int(f.stem) if numbered else k), img
        return
    if p.suffix.lower() not in VIDEO_EXT and p.suffix.lower() not in IMAGE_EXT:
        raise MOTSFormatError(f"unsupported input type {p.suffix!r} (video: {VIDEO_EXT}, or an image folder)", p)
    if p.suffix.lower() in IMAGE_EXT:
        img = cv2.imread(str(p), cv2.IMREAD_COLOR)
        if img is None:
            raise MOTSFormatError("cannot decode image", p)
        yield 0, img
        return
    cap = cv2.VideoCapture(str(p))
    if not cap.isOpened():
        raise MOTSFormatError("cannot open video (codec not supported by OpenCV?)", p)
    t = 0
    try:
        while max_frames is None or t < max_frames:
            ok, img = cap.read()
            if not ok:
                break
            yield t, img
            t += 1
    finally:
        cap.release()
    if t == 0:
        raise MOTSFormatError("video has no decodable frames", p)
