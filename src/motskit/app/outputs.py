"""Streaming outputs, written frame by frame while a sequence is tracked.

Each output goes to `<name>.partial` (appended and flushed every frame, so a crash keeps
what was done) and is renamed to its final name when the sequence is complete:

- KITTI MOTS txt (`KittiTxtSink`): `frame id class h w rle`, masks made disjoint.
- per-track trajectories, JSON lines (`TrajectorySink`): one line per track, written
  when the track can no longer be matched (or at the end): id, class, and per frame the
  box (x0, y0, x1, y1, exclusive), centre of mass (x, y), score and the centres the
  tracker's motion model predicts for the next frames.
- MOT-style box CSV (`BoxCsvSink`): `frame,id,bb_left,bb_top,bb_width,bb_height,conf,-1,-1,-1`
  with 1-based frames as in MOTChallenge (KITTI frame t is MOT frame t + 1).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from motskit.data import kitti_mots as km
from motskit.data import masks as mk
from motskit.data.classes import CLASS_NAMES
from motskit.data.containers import Detections
from motskit.fileio import PartialFile


def disjoint_frame(det: Detections, where: str, t: int) -> Detections:
    """The masks of one frame as written: ids set and unique, pairwise disjoint (higher
    score wins), empty masks dropped (what kitti_mots.write_txt does per frame)."""
    if len(det) == 0:
        return det
    if (det.ids < 0).any():
        raise ValueError(f"{where}: frame {t}: detections without ids cannot be written as tracks")
    uniq, cnt = np.unique(det.ids, return_counts=True)
    if (cnt > 1).any():
        raise ValueError(f"{where}: frame {t}: track id {int(uniq[cnt > 1][0])} given to more than one mask")
    if mk.overlapping_pair(det.get_rles()) is None:
        return det.select(det.areas > 0)
    return det.disjoint()


class KittiTxtSink:
    def __init__(self, path):
        self.file = PartialFile(path, encoding="ascii")
        self.path = self.file.path

    def write(self, t: int, det: Detections, tracker=None) -> None:
        if len(det):
            self.file.write_lines(km.format_lines(t, det))

    def commit(self) -> Path:
        return self.file.commit()

    def close(self) -> None:
        self.file.close()


class BoxCsvSink:
    HEADER = "frame,id,bb_left,bb_top,bb_width,bb_height,conf,x,y,z"

    def __init__(self, path):
        self.file = PartialFile(path)
        self.path = self.file.path
        self.file.write_lines([self.HEADER])

    def write(self, t: int, det: Detections, tracker=None) -> None:
        rows = []
        for k in range(len(det)):
            x0, y0, x1, y1 = (float(v) for v in det.boxes[k])
            rows.append(f"{t + 1},{int(det.ids[k])},{x0:.1f},{y0:.1f},{x1 - x0:.1f},{y1 - y0:.1f},"
                        f"{float(det.scores[k]):.4f},-1,-1,-1")
        self.file.write_lines(rows)

    def commit(self) -> Path:
        return self.file.commit()

    def close(self) -> None:
        self.file.close()


class TrajectorySink:
    """Per-track JSON lines. A track's line is written once the tracker no longer holds it
    (`tracker.live_ids()`), so memory holds only live tracks. predicted_centres per frame:
    `tracker.predict_centres(ids, steps)`, the tracker's motion model (camera motion
    included) right after that frame's update."""

    def __init__(self, path, steps: int = 5):
        self.file = PartialFile(path)
        self.path = self.file.path
        self.steps = int(steps)
        self.open: dict[int, dict] = {}
        self.written = 0

    def write(self, t: int, det: Detections, tracker) -> None:
        if len(det):
            cen = mk.rle_centres(det.get_rles())  # no decode of the masks
            ids = [int(i) for i in det.ids]
            pred = tracker.predict_centres(ids, self.steps) if self.steps > 0 else {}
            for k, i in enumerate(ids):
                rec = self.open.get(i)
                if rec is None:
                    c = int(det.classes[k])
                    rec = self.open[i] = {"id": i, "class": CLASS_NAMES.get(c, str(c)), "class_id": c,
                                          "frames": []}
                obs = {"frame": t, "box": [round(float(v), 1) for v in det.boxes[k]],
                       "centre": [round(float(v), 2) for v in cen[k]], "score": round(float(det.scores[k]), 4)}
                if self.steps > 0:
                    obs["predicted_centres"] = [[round(float(x), 2) for x in p] for p in pred.get(i, [])]
                rec["frames"].append(obs)
        live = tracker.live_ids()
        self._flush([i for i in self.open if i not in live])

    def _flush(self, ids) -> None:
        lines = [json.dumps(self.open.pop(i), separators=(",", ":")) for i in sorted(ids)]
        self.written += len(lines)
        self.file.write_lines(lines)

    def commit(self) -> Path:
        self._flush(list(self.open))
        return self.file.commit()

    def close(self) -> None:
        self.file.close()
