"""Fixtures of the SOLOv2 training tests: a tiny KITTI MOTS layout dataset written on the
fly (coloured rectangles on noise; cars wide, pedestrians tall, one ignore region)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from motskit.data.containers import Detections
from motskit.data.kitti_mots import write_seqmap, write_txt


def write_toy_kitti(root: Path, seqs: dict[str, int], size=(64, 96), seed: int = 0,
                    splits: dict[str, list[str]] | None = None) -> Path:
    rng = np.random.default_rng(seed)
    h, w = size
    for s, n in seqs.items():
        frames = {}
        (root / "image_02" / s).mkdir(parents=True, exist_ok=True)
        for t in range(n):
            img = rng.integers(0, 60, size=(h, w, 3), dtype=np.uint8)
            masks, classes, ids = [], [], []
            # a car (wide box) on the left half, a pedestrian (tall box) on the right half
            x0 = int(rng.integers(2, w // 2 - 34)); y0 = int(rng.integers(2, h - 22))
            m = np.zeros((h, w), bool); m[y0:y0 + 16, x0:x0 + 32] = True
            masks.append(m); classes.append(1); ids.append(1001)
            x0 = int(rng.integers(w // 2 + 2, w - 14)); y0 = int(rng.integers(2, h - 34))
            m = np.zeros((h, w), bool); m[y0:y0 + 28, x0:x0 + 10] = True
            masks.append(m); classes.append(2); ids.append(2001)
            ign = np.zeros((h, w), bool); ign[:3, :8] = True
            ign &= ~(masks[0] | masks[1])
            masks.append(ign); classes.append(10); ids.append(10000)
            img[masks[0]] = (40, 40, 220)
            img[masks[1]] = (220, 200, 30)
            cv2.imwrite(str(root / "image_02" / s / f"{t:06d}.png"), img)
            frames[t] = Detections.from_bitmaps(np.stack(masks), classes, ids=ids)
        write_txt(root / "instances_txt" / f"{s}.txt", frames)
    for name, lst in (splits or {}).items():
        write_seqmap(root / f"{name}.seqmap", {s: seqs[s] for s in lst})
    return root


@pytest.fixture
def toy_kitti(tmp_path):
    def make(seqs=None, size=(64, 96), seed=0, splits=None, name="toy"):
        seqs = seqs or {"0000": 3, "0001": 2}
        return write_toy_kitti(tmp_path / name, seqs, size, seed, splits)
    return make
