"""Frame sources: files, folders, camera indices and stream URLs, checked when opened;
frames read ahead on a thread in order, with errors raised where they happened."""

from __future__ import annotations

import threading
import time

import cv2
import numpy as np
import pytest

from motskit.app.sources import open_source, read_ahead_iter
from motskit.data.errors import MOTSFormatError


def _video(path, n=8, fps=12.0, size=(32, 48)):
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, (size[1], size[0]))
    for k in range(n):
        w.write(np.full((*size, 3), 20 * k, np.uint8))
    w.release()
    return path


def test_read_ahead_keeps_order_and_runs_on_another_thread():
    seen = []

    def gen():
        for k in range(20):
            seen.append(threading.current_thread().name)
            yield k

    assert list(read_ahead_iter(gen(), 3)) == list(range(20))
    assert set(seen) == {"motskit-read-ahead"}


def test_read_ahead_raises_the_producer_error_at_its_item():
    def gen():
        yield 0
        yield 1
        raise MOTSFormatError("cannot decode image", "x.png", frame=2)

    got = []
    with pytest.raises(MOTSFormatError, match="x.png, frame 2"):
        for item in read_ahead_iter(gen(), 4):
            got.append(item)
    assert got == [0, 1]


def test_read_ahead_stops_the_thread_when_the_consumer_stops():
    produced = []

    def gen():
        for k in range(10_000):
            produced.append(k)
            yield k

    it = read_ahead_iter(gen(), 2)
    assert next(it) == 0
    it.close()
    time.sleep(0.3)
    n = len(produced)
    time.sleep(0.2)
    assert len(produced) == n and n < 10


def test_video_source_knows_count_fps_and_reads_ahead(tmp_path):
    src = open_source(_video(tmp_path / "v.avi"))
    assert (src.kind, src.expected, src.fps, src.size) == ("video", 8, 12.0, (32, 48))
    frames = list(src.frames(read_ahead=2))
    assert [t for t, _ in frames] == list(range(8)) and src.read == 8 and not src.warnings
    assert [t for t, _ in src.frames(max_frames=3)] == [0, 1, 2]


def test_stream_url_is_a_live_source(tmp_path):
    v = _video(tmp_path / "v.avi")
    src = open_source(f"file://{v}")
    assert src.kind == "stream" and src.expected is None
    assert len(list(src.frames(max_frames=5))) == 5


def test_missing_camera_is_a_clear_error():
    with pytest.raises(MOTSFormatError, match="cannot open camera '57'"):
        open_source("57")


def test_image_folder_checks(tmp_path):
    d = tmp_path / "f"
    d.mkdir()
    with pytest.raises(MOTSFormatError, match="no images"):
        open_source(d)
    for k in range(3):
        cv2.imwrite(str(d / f"{k:06d}.jpg"), np.zeros((20, 30, 3), np.uint8))
    cv2.imwrite(str(d / "000003.jpg"), np.zeros((21, 30, 3), np.uint8))  # no PNG header: found when read
    src = open_source(d)
    assert src.expected == 4
    with pytest.raises(MOTSFormatError, match=r"000003.jpg, frame 3: frame size 21x30 differs"):
        list(src.frames())
    (d / "000002.jpg").write_bytes(b"not an image")
    with pytest.raises(MOTSFormatError, match="000002.jpg, frame 2: cannot decode image"):
        list(open_source(d).frames())
