"""`motskit associate`: track from detection files, one KITTI MOTS txt per sequence in (id
column ignored, optional 7th column = score), one valid, disjoint KITTI MOTS txt per
sequence out, in constant memory.

Every input is read and validated first, so bad input fails before any output exists.
Then each sequence is tracked frame by frame: a frame's tracks are written at once (to
`<seq>.txt.partial`, appended and flushed) and its masks released; offline stitching
(motskit.tracking.stitch) keeps only per-track observations (class, frame, centre of
mass, size), and when the sequence is complete a second pass over the written file
relabels the stitched ids into `<seq>.txt` (atomic rename). Memory holds the inputs' RLE
strings (each sequence's released once tracked), the tracker's live tracks and the
observations, never the decoded masks of more than one frame.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import cv2
import numpy as np

from motskit.app.outputs import KittiTxtSink, disjoint_frame
from motskit.data import kitti_mots
from motskit.data.containers import Detections, Sequence
from motskit.data.errors import MOTSFormatError
from motskit.fileio import atomic_write
from motskit.tracking.stitch import links as stitch_links
from motskit.tracking.stitch import observe, root_of, stitch
from motskit.tracking.config import TrackerConfig
from motskit.tracking.tracker import Tracker


def stitch_on(config: TrackerConfig) -> bool:
    return config.stitch.max_gap > 0


def iter_tracked(seq: Sequence, config: TrackerConfig, embed=None, release: bool = False):
    """Run a fresh Tracker over every frame of `seq`: yields (t, tracks) per frame with
    tracks (disjoint, ids set). release: drop each input frame from `seq` once tracked
    (its decoded masks go with it)."""
    tracker = Tracker(config)
    for t in range(seq.num_frames):
        det = seq.frames.pop(t, None) if release else seq.frames.get(t)
        if det is None:
            det = Detections.empty(seq.height, seq.width)
        if embed is not None and len(det):
            det.embeddings = np.asarray(embed(t, det), dtype=np.float32)
        yield t, tracker.update(det, frame=t)


def track_sequence(seq: Sequence, config: TrackerConfig, embed=None, offline: bool = True) -> dict:
    """In memory, for small inputs (tests, validation): {frame: Detections with ids}.

    embed: optional callable (frame index, Detections) -> (N, D) embeddings.
    offline: then stitch the tracks (motskit.tracking.stitch), since the whole sequence is
    at hand. For files, `associate_dir` does the same in constant memory."""
    out = {t: res for t, res in iter_tracked(seq, config, embed) if len(res)}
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


def relabel_file(src: Path, dst: Path, root) -> int:
    """Copy KITTI MOTS txt `src` to `dst` (atomically) with every id i replaced by root(i);
    line by line, so memory does not depend on the file's size. Returns lines written."""
    n = 0
    with atomic_write(dst) as tmp, open(src, encoding="ascii") as fin, \
            open(tmp, "w", encoding="ascii", newline="\n") as fout:
        for line in fin:
            t, i, rest = line.split(" ", 2)
            fout.write(f"{t} {root(int(i))} {rest}")
            n += 1
    return n


def track_file(seq: Sequence, out_path: Path, config: TrackerConfig, embed=None, offline: bool = True) -> dict:
    """Track `seq` into `out_path` in constant memory (see the module docstring); the input
    frames are released from `seq` as they are tracked. Returns counts."""
    sink = KittiTxtSink(out_path)
    obs: dict = {}
    stitching = offline and stitch_on(config)
    masks, ids = 0, set()
    num_frames = seq.num_frames
    try:
        for t, res in iter_tracked(seq, config, embed, release=True):
            res = disjoint_frame(res, str(out_path), t)
            sink.write(t, res)
            if stitching and len(res):
                observe(obs, t, res)
            masks += len(res)
            ids.update(int(i) for i in res.ids)
            del res
    except BaseException:
        sink.close()
        raise
    sink.close()
    links = stitch_links(obs, config, num_frames) if stitching else {}
    if links:
        root = root_of(links)
        relabel_file(sink.file.partial, out_path, root)
        os.unlink(sink.file.partial)
        ids = {root(i) for i in ids}
    else:
        os.replace(sink.file.partial, out_path)
    return {"tracked_masks": masks, "tracks": len(ids), "stitched_pairs": len(links)}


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

    images + embedder (an object with .embed(image_bgr, dets) -> (N, D) and
    .reset(seed)) enable appearance; the embedder is re-seeded at the start of every
    sequence, so each sequence's output does not depend on which sequences ran before it.
    offline: stitch the tracks after tracking. Outputs are written as `.partial` files and
    renamed when complete; nothing is written for a sequence whose input is bad.
    """
    from motskit.app.checks import check_output_dir

    det_dir, out_dir = Path(det_dir), Path(out_dir)
    if not det_dir.is_dir():
        raise FileNotFoundError(f"{det_dir}: detections folder not found")
    files = sorted(det_dir.glob("*.txt"))
    if not files:
        raise ValueError(f"{det_dir}: no *.txt detection files")
    if (images is None) != (embedder is None):
        raise ValueError("--images and --embedder go together")
    if out_dir.resolve() == det_dir.resolve():
        raise ValueError(f"--out {out_dir}: is the detections folder; the outputs would replace the inputs")
    find = _image_finder(images) if images is not None else None
    check_output_dir(out_dir)
    # read (and validate) everything first, so bad input fails before any output exists;
    # held as RLE strings only (frames are released as they are tracked)
    seqs = [kitti_mots.read_txt(f, with_scores=True, ignore_ids=True) for f in files]
    stats = {}
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover
        tqdm = None
    order = list(range(len(files)))
    it = tqdm(order, desc="associate", unit="seq") if progress and tqdm is not None else order
    for k in it:
        f, seq = files[k], seqs[k]
        seqs[k] = None  # released once tracked
        embed = None
        if find is not None:
            name = seq.name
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

        n_frames = seq.num_frames
        n_det = int(sum(len(d) for d in seq.frames.values()))
        t0 = time.perf_counter()
        res = track_file(seq, out_dir / f.name, config, embed, offline)
        del seq
        stats[f.stem] = {
            "frames": n_frames,
            "detections": n_det,
            **res,
            "seconds": round(time.perf_counter() - t0, 4),
            "seed": seed if embedder is not None else None,
        }
    return stats


__all__ = ["associate_dir", "iter_tracked", "relabel_file", "track_file", "track_sequence"]
