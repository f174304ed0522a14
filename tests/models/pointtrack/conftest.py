"""A tiny KITTI MOTS layout written by hand: 2 sequences x 8 frames of 40x64, two cars of
different colours moving in opposite directions, a pedestrian and an ignore region."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from motskit.data.containers import Detections
from motskit.data.kitti_mots import write_seqmap, write_txt

H, W, T = 40, 64, 8


def write_tiny(root, seqs=("0000", "0001")):
    for si, seq in enumerate(seqs):
        rng = np.random.default_rng(si)
        frames = {}
        (root / "training" / "image_02" / seq).mkdir(parents=True, exist_ok=True)
        for t in range(T):
            img = rng.integers(0, 40, (H, W, 3), dtype=np.uint8)
            m = np.zeros((4, H, W), bool)
            m[0, 10:22, 4 + 5 * t:16 + 5 * t] = True  # car 1001, red-ish, moving right
            m[1, 12:24, 48 - 5 * t:60 - 5 * t] = True  # car 1002, blue-ish, moving left
            m[1] &= ~m[0]
            m[2, 26:38, 30:35] = True  # pedestrian 2001, standing
            m[3, 0:5, 0:10] = True  # ignore region
            img[m[0]] = (40, 40, 220)
            img[m[1]] = (220, 60, 30)
            img[m[2]] = (30, 200, 30)
            cv2.imwrite(str(root / "training" / "image_02" / seq / f"{t:06d}.png"), img)
            frames[t] = Detections.from_bitmaps(m, [1, 1, 2, 10], ids=[1001, 1002, 2001, 10000])
        write_txt(root / "instances_txt" / f"{seq}.txt", frames)
    write_seqmap(root / "train.seqmap", {seqs[0]: T})
    write_seqmap(root / "val.seqmap", {seqs[1]: T})
    return root


@pytest.fixture(scope="session")
def tiny_root(tmp_path_factory):
    return write_tiny(tmp_path_factory.mktemp("tiny_kitti"))
