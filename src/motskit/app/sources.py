"""Frame sources: a video file, a folder of images, one image, a camera index or a stream URL.

`open_source(spec)` checks the source before any model is loaded or frame processed: it
exists and is readable, its first frame decodes, its frame count is known (files) and its
frame rate (video: the container's; else None). `FrameSource.frames()` yields
(frame_index, BGR uint8 image); with `read_ahead` > 0 the decoding runs on a thread, that
many frames ahead, so it overlaps the model. After iterating, `.read` holds the frames
read and `.warnings` what went wrong without stopping the run (a video that ends before
its container's frame count).
"""

from __future__ import annotations

import queue
import struct
import sys
import threading
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from motskit.data.errors import MOTSFormatError

IMAGE_EXT = (".png", ".jpg", ".jpeg", ".bmp")
VIDEO_EXT = (".mp4", ".avi", ".mov", ".mkv", ".webm", ".m4v")
STREAM_SCHEMES = ("rtsp://", "rtmp://", "http://", "https://", "udp://", "tcp://", "file://")


def _image_files(folder: Path) -> list[Path]:
    return sorted(f for f in folder.iterdir() if f.suffix.lower() in IMAGE_EXT)


def png_size(path: Path) -> tuple[int, int] | None:
    """(height, width) from a PNG header, None if the file is not a PNG."""
    with open(path, "rb") as f:
        head = f.read(24)
    if len(head) < 24 or head[:8] != b"\x89PNG\r\n\x1a\n" or head[12:16] != b"IHDR":
        return None
    w, h = struct.unpack(">II", head[16:24])
    return int(h), int(w)


def is_live(spec) -> bool:
    s = str(spec)
    return s.isdigit() or s.lower().startswith(STREAM_SCHEMES)


@dataclass
class FrameSource:
    """An opened source. kind: video | images | image | camera | stream."""

    spec: str
    kind: str
    name: str
    expected: int | None  # frames the source says it has (None: live, unknown)
    fps: float | None
    size: tuple[int, int]  # (height, width) of the first frame
    files: list[Path] = field(default_factory=list, repr=False)
    read: int = 0
    warnings: list[str] = field(default_factory=list)

    def _capture(self):
        arg = int(self.spec) if self.kind == "camera" else self.spec
        cap = cv2.VideoCapture(arg)
        if not cap.isOpened():
            raise MOTSFormatError(f"cannot open {self.kind} (no longer available?)", self.spec)
        return cap

    def _iter(self, max_frames: int | None) -> Iterator[tuple[int, np.ndarray]]:
        self.read = 0
        if self.kind in ("images", "image"):
            files = self.files[:max_frames] if max_frames else self.files
            numbered = all(f.stem.isdigit() for f in self.files)
            for k, f in enumerate(files):
                img = cv2.imread(str(f), cv2.IMREAD_COLOR)
                if img is None:
                    raise MOTSFormatError("cannot decode image", f, frame=k)
                if img.shape[:2] != self.size:
                    raise MOTSFormatError(
                        f"frame size {img.shape[0]}x{img.shape[1]} differs from the first frame's "
                        f"{self.size[0]}x{self.size[1]} ({self.files[0].name}); all frames of a "
                        "sequence must have one size", f, frame=k)
                self.read += 1
                yield (int(f.stem) if numbered else k), img
            return
        cap = self._capture()
        try:
            while max_frames is None or self.read < max_frames:
                ok, img = cap.read()
                if not ok:
                    break
                if img.shape[:2] != self.size:
                    raise MOTSFormatError(f"frame size {img.shape[0]}x{img.shape[1]} changed from "
                                          f"{self.size[0]}x{self.size[1]}", self.spec, frame=self.read)
                yield self.read, img
                self.read += 1
        finally:
            cap.release()
        want = self.expected if max_frames is None or self.expected is None else min(self.expected, max_frames)
        if self.kind == "video" and want is not None and self.read < want:
            msg = (f"{self.spec}: video ended after {self.read} of {want} frames "
                   f"(the file says {self.expected}); truncated or damaged file?")
            self.warnings.append(msg)
            print(f"motskit: warning: {msg}", file=sys.stderr)

    def frames(self, max_frames: int | None = None, read_ahead: int = 0) -> Iterator[tuple[int, np.ndarray]]:
        """(frame index, BGR image); max_frames None = all. read_ahead: frames decoded ahead
        on a thread (0: in the caller's thread)."""
        if max_frames is not None and max_frames < 1:
            raise ValueError(f"max_frames must be >= 1 (or None for all), got {max_frames}")
        it = self._iter(max_frames)
        return read_ahead_iter(it, read_ahead) if read_ahead > 0 else it

    def total(self, max_frames: int | None = None) -> int | None:
        if self.expected is None:
            return max_frames
        return self.expected if max_frames is None else min(self.expected, max_frames)


_END = object()


def read_ahead_iter(it: Iterator, depth: int) -> Iterator:
    """Run iterator `it` on a thread, at most `depth` items ahead; its exceptions are
    raised in the consumer, at the item where they happened. Stopping early (break,
    exception in the consumer) stops the thread."""
    q: queue.Queue = queue.Queue(maxsize=depth)
    stop = threading.Event()

    def put(item) -> bool:
        while not stop.is_set():
            try:
                q.put(item, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def work():
        try:
            for item in it:
                if not put((None, item)):
                    return
            put((None, _END))
        except BaseException as e:  # noqa: BLE001 - handed to the consumer
            put((e, None))
        finally:
            close = getattr(it, "close", None)
            if close is not None:
                close()

    th = threading.Thread(target=work, name="motskit-read-ahead", daemon=True)
    th.start()
    try:
        while True:
            err, item = q.get()
            if err is not None:
                raise err
            if item is _END:
                return
            yield item
    finally:
        stop.set()
        th.join(timeout=5)


def open_source(spec, name: str | None = None) -> FrameSource:
    """Open and check a source (see the module docstring). spec: path, camera index
    ('0'), or stream URL (rtsp://, http://, ...)."""
    s = str(spec)
    if is_live(s):
        kind = "camera" if s.isdigit() else "stream"
        cap = cv2.VideoCapture(int(s) if kind == "camera" else s)
        try:
            if not cap.isOpened():
                raise MOTSFormatError(f"cannot open {kind} {s!r} (no such device, or OpenCV cannot read it)", s)
            ok, img = cap.read()
            if not ok:
                raise MOTSFormatError(f"{kind} {s!r} opened but gives no frames", s)
            fps = cap.get(cv2.CAP_PROP_FPS) or None
        finally:
            cap.release()
        return FrameSource(s, kind, name or (f"camera{s}" if kind == "camera" else "stream"), None,
                           float(fps) if fps and np.isfinite(fps) and fps > 0 else None, img.shape[:2])
    p = Path(s)
    if not p.exists():
        raise FileNotFoundError(f"{p}: no such video, image folder, image, camera index or stream URL")
    if p.is_dir():
        try:
            files = _image_files(p)
        except PermissionError:
            raise MOTSFormatError("cannot list folder (permission denied)", p) from None
        if not files:
            raise MOTSFormatError(f"no images ({', '.join(IMAGE_EXT)}) in folder", p)
        first = cv2.imread(str(files[0]), cv2.IMREAD_COLOR)
        if first is None:
            raise MOTSFormatError("cannot decode image", files[0], frame=0)
        size = first.shape[:2]
        for k, f in enumerate(files):  # PNG headers: mixed sizes found before any work
            hw = png_size(f)
            if hw is not None and hw != size:
                raise MOTSFormatError(
                    f"frame size {hw[0]}x{hw[1]} differs from the first frame's {size[0]}x{size[1]} "
                    f"({files[0].name}); all frames of a sequence must have one size", f, frame=k)
        return FrameSource(s, "images", name or p.name, len(files), None, size, files)
    suf = p.suffix.lower()
    if suf in IMAGE_EXT:
        img = cv2.imread(s, cv2.IMREAD_COLOR)
        if img is None:
            raise MOTSFormatError("cannot decode image", p)
        return FrameSource(s, "image", name or p.stem, 1, None, img.shape[:2], [p])
    if suf not in VIDEO_EXT:
        raise MOTSFormatError(f"unsupported input type {p.suffix!r} (video: {', '.join(VIDEO_EXT)}; "
                              "or an image folder, a camera index, a stream URL)", p)
    try:
        with open(p, "rb") as f:
            f.read(1)
    except OSError as e:
        raise MOTSFormatError(f"cannot read: {e.strerror}", p) from None
    cap = cv2.VideoCapture(s)
    try:
        if not cap.isOpened():
            raise MOTSFormatError("cannot open video (codec not supported by OpenCV, or not a video)", p)
        n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
        fps = cap.get(cv2.CAP_PROP_FPS)
        ok, img = cap.read()
        if not ok:
            raise MOTSFormatError("video has no decodable frames", p)
    finally:
        cap.release()
    return FrameSource(s, "video", name or p.stem, n if n > 0 else None,
                       float(fps) if fps and np.isfinite(fps) and fps > 0 else None, img.shape[:2])


def count_frames(source) -> int | None:
    return open_source(source).expected


def iter_frames(source, max_frames: int | None = None) -> Iterator[tuple[int, np.ndarray]]:
    """Yield (frame_index, BGR uint8 image) of a source (see `open_source`). Image folders
    use the file order (and the number in the name when every name is a number, as in KITTI)."""
    return open_source(source).frames(max_frames)
