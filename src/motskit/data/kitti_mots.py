"""KITTI MOTS / MOTSChallenge files: txt (`frame id class h w rle [score]`), 16-bit PNG
instance maps, seqmaps, and the dataset layout as downloaded.

Layout (root = the folder that holds these):
    instances_txt/0000.txt
    instances/0000/000000.png
    training/image_02/0000/000000.png   (or image_02/0000/000000.png)
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from motskit.data import masks as mk
from motskit.data.classes import IGNORE, VALID_CLASS_IDS
from motskit.data.containers import Detections, Sequence
from motskit.data.errors import MOTSFormatError
from motskit.data.rle_check import rle_totals

IGNORE_ID = 10000


def read_txt(
    path,
    num_frames: int | None = None,
    size: tuple[int, int] | None = None,
    with_scores: bool = False,
    ignore_ids: bool = False,
    validate: bool = True,
    name: str | None = None,
) -> Sequence:
    """Read one sequence's KITTI MOTS txt.

    num_frames: the known sequence length (frames >= it are an error); inferred if None.
    size: (h, w) expected for every line; taken from the file if None (all lines must agree).
    with_scores: accept an optional 7th column (detection score, default 1.0).
    ignore_ids: the id column is not used (detections); ids become -1.
    validate: check classes, RLE sizes, duplicate ids, and pairwise-disjoint masks.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="ascii", errors="strict")
    except UnicodeDecodeError as e:
        raise MOTSFormatError(f"non-ASCII byte at offset {e.start}", path) from None
    except OSError as e:
        raise MOTSFormatError(f"cannot read: {e.strerror}", path) from None
    ncol = (6, 7) if with_scores else (6,)
    # Fast path: split off the RLE (and score) of every line, parse all numeric fields with
    # one numpy call; on any failure the line-by-line check names the offending line.
    texts, lines = [], []
    for ln, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if line:
            lines.append(ln)
            texts.append(line)
    n = len(texts)
    nf = np.fromiter((t.count(" ") for t in texts), dtype=np.int64, count=n) + 1
    parsed = None
    if np.isin(nf, ncol).all():
        try:
            scores = np.ones(n, dtype=np.float64)
            has7 = np.flatnonzero(nf == 7)
            if len(has7):
                for i in has7.tolist():
                    texts[i], sc = texts[i].rsplit(" ", 1)
                    scores[i] = float(sc)
            parts = [t.rsplit(" ", 1) for t in texts]
            counts = [q[1] for q in parts]
            head = np.fromstring(" ".join([q[0] for q in parts]), dtype=np.int64, sep=" ")
            if head.size == 5 * n:
                head = head.reshape(n, 5)
                ok = ((head[:, 0] >= 0).all() and (head[:, 3] > 0).all() and (head[:, 4] > 0).all()
                      and (np.isfinite(scores) & (scores >= 0) & (scores <= 1)).all())
                if ok:
                    parsed = head, scores
        except ValueError:
            parsed = None
    if parsed is None:
        rows = [t.split(" ") for t in (raw.strip() for raw in text.splitlines()) if t]
        _check_lines_slow(rows, lines, ncol, with_scores, path)  # raises
        raise MOTSFormatError("could not parse the file", path)  # pragma: no cover (slow check raises)
    head, scores = parsed
    frames, ids, classes, hs, ws = (np.ascontiguousarray(head[:, i]) for i in range(5))
    if len(frames) and size is None:
        size = (int(hs[0]), int(ws[0]))
    if len(frames):
        bad = np.nonzero((hs != size[0]) | (ws != size[1]))[0]
        if len(bad):
            i = bad[0]
            raise MOTSFormatError(
                f"image size {hs[i]}x{ws[i]} differs from the sequence's {size[0]}x{size[1]}",
                path, lines[i], int(frames[i]),
            )
    if num_frames is not None and len(frames):
        bad = np.nonzero(frames >= num_frames)[0]
        if len(bad):
            i = bad[0]
            raise MOTSFormatError(
                f"frame index {frames[i]} beyond the sequence length {num_frames}",
                path, lines[i], int(frames[i]),
            )
    if validate and len(frames):
        bad = np.nonzero(~np.isin(classes, list(VALID_CLASS_IDS)))[0]
        if len(bad):
            i = bad[0]
            raise MOTSFormatError(f"unknown class {classes[i]} (known: 1 car, 2 pedestrian, 10 ignore)", path, lines[i], int(frames[i]))
        totals, ok = rle_totals(counts)
        bad = np.nonzero(~ok | (totals != hs * ws))[0]
        if len(bad):
            i = bad[0]
            raise MOTSFormatError(
                f"RLE does not decode to {hs[i]}x{ws[i]} (runs sum to {totals[i]}, "
                f"{'valid' if ok[i] else 'corrupt'} string)",
                path, lines[i], int(frames[i]),
            )
    if size is None:
        size = (0, 0)
    n_frames = num_frames if num_frames is not None else (int(frames.max()) + 1 if len(frames) else 0)
    seq_frames: dict[int, Detections] = {}
    if not len(frames):
        return Sequence(name or path.stem, size[0], size[1], seq_frames, n_frames)
    if validate and not ignore_ids:
        _check_duplicate_ids(frames, ids, lines, path)
    order = np.argsort(frames, kind="stable")
    fs = frames[order]
    bounds = np.flatnonzero(fs[1:] != fs[:-1]) + 1
    starts = np.concatenate([[0], bounds]).tolist()
    stops = np.concatenate([bounds, [len(order)]]).tolist()
    out_ids = np.full(len(frames), -1, dtype=np.int64) if ignore_ids else ids
    cls_o, sc_o, id_o = classes[order], scores[order].astype(np.float32), out_ids[order]
    h0, w0 = size
    check_overlap = validate and not ignore_ids
    all_rles = [{"size": [h0, w0], "counts": c} for c in counts]
    boxes = mk.rle_boxes(all_rles) if check_overlap else None
    for a, b in zip(starts, stops):
        t = int(fs[a])
        grp = order[a:b].tolist()
        rles = [all_rles[i] for i in grp]
        det = Detections(h0, w0, cls_o[a:b], sc_o[a:b], id_o[a:b], rles=rles)
        if check_overlap and b - a > 1:
            pair = mk.overlapping_pair(rles, boxes[grp])
            if pair is not None:
                i, j = pair
                raise MOTSFormatError(
                    f"masks overlap (lines {lines[grp[i]]} and {lines[grp[j]]}, ids {det.ids[i]} and "
                    f"{det.ids[j]}); masks in one frame must be disjoint",
                    path, lines[grp[j]], t,
                )
        seq_frames[t] = det
    return Sequence(name or path.stem, size[0], size[1], seq_frames, n_frames)



def _check_lines_slow(rows, lines, ncol, with_scores, path) -> None:
    """Line-by-line checks with messages naming the line (only run on bad input)."""
    for f, ln in zip(rows, lines):
        line = " ".join(f)
        if len(f) not in ncol:
            want = " or ".join(str(c) for c in ncol)
            raise MOTSFormatError(
                f"expected {want} space-separated fields (frame id class h w rle"
                f"{' [score]' if with_scores else ''}), got {len(f)}",
                path, ln,
            )
        try:
            t, oid, c, h, w = (int(v) for v in f[:5])
        except ValueError:
            raise MOTSFormatError(f"frame, id, class, h, w must be integers: {line[:60]!r}", path, ln) from None
        if len(f) == 7:
            try:
                score = float(f[6])
            except ValueError:
                raise MOTSFormatError(f"score is not a number: {f[6]!r}", path, ln) from None
            if not (0.0 <= score <= 1.0) or not np.isfinite(score):
                raise MOTSFormatError(f"score {score} outside [0, 1]", path, ln, t)
        if t < 0:
            raise MOTSFormatError(f"negative frame index {t}", path, ln)
        if h <= 0 or w <= 0:
            raise MOTSFormatError(f"image size {h}x{w} must be positive", path, ln, t)

def _check_duplicate_ids(frames, ids, lines, path) -> None:
    """An id twice in one frame -> error naming both lines (first offending frame)."""
    order = np.lexsort((ids, frames))
    f, i = frames[order], ids[order]
    dup = np.flatnonzero((f[1:] == f[:-1]) & (i[1:] == i[:-1]))
    if len(dup):
        t, oid = int(f[dup[0]]), int(i[dup[0]])
        ln = sorted(lines[k] for k in np.flatnonzero((frames == t) & (ids == oid)))
        raise MOTSFormatError(f"object id {oid} appears more than once (lines {ln})", path, ln[1], t)


def _validate_frame(det: Detections, lines, path, t, check_ids=True, check_overlap=True):
    if check_ids:
        uniq, cnt = np.unique(det.ids, return_counts=True)
        if (cnt > 1).any():
            dup = uniq[cnt > 1][0]
            ln = [lines[i] for i in np.nonzero(det.ids == dup)[0]]
            raise MOTSFormatError(f"object id {dup} appears more than once (lines {ln})", path, ln[1], t)
    if check_overlap and len(det) > 1:
        pair = mk.overlapping_pair(det.get_rles())
        if pair is not None:
            i, j = pair
            raise MOTSFormatError(
                f"masks overlap (lines {lines[i]} and {lines[j]}, ids {det.ids[i]} and {det.ids[j]}); "
                "masks in one frame must be disjoint",
                path, lines[j], t,
            )


def format_lines(t: int, det: Detections, with_scores: bool = False) -> list[str]:
    rles = det.get_rles()
    out = []
    for k, r in enumerate(rles):
        c = r["counts"]
        c = c.decode("ascii") if isinstance(c, bytes) else c
        s = f"{t} {int(det.ids[k])} {int(det.classes[k])} {det.height} {det.width} {c}"
        if with_scores:
            s += f" {float(det.scores[k]):.6f}"
        out.append(s)
    return out


def write_txt(path, frames: dict[int, Detections], with_scores: bool = False) -> None:
    """Write a sequence. Overlapping masks are resolved (higher score wins) and masks left
    empty are dropped, so the file is always valid. Written atomically (tmp + rename)."""
    path = Path(path)
    lines = []
    for t in sorted(frames):
        det = frames[t]
        if len(det) == 0:
            continue
        if (det.ids < 0).any():
            raise ValueError(f"{path}: frame {t}: detections without ids cannot be written as tracks")
        uniq, cnt = np.unique(det.ids, return_counts=True)
        if (cnt > 1).any():
            raise ValueError(f"{path}: frame {t}: track id {int(uniq[cnt > 1][0])} given to more than one mask")
        if mk.overlapping_pair(det.get_rles()) is None:
            det = det.select(det.areas > 0)  # already disjoint: no decode needed
        else:
            det = det.disjoint()
        lines.extend(format_lines(t, det, with_scores))
    from motskit.fileio import atomic_write_text

    atomic_write_text(path, "".join(s + "\n" for s in lines), encoding="ascii")


def read_png(path) -> np.ndarray:
    """A 16-bit instance PNG -> (H, W) int array of object ids (0 background)."""
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise MOTSFormatError("cannot read PNG", path)
    if img.ndim != 2 or img.dtype != np.uint16:
        raise MOTSFormatError(f"expected a single-channel 16-bit PNG, got {img.dtype} {img.shape}", path)
    return img.astype(np.int64)


def png_to_detections(id_map: np.ndarray) -> Detections:
    """Instance map -> Detections (class = id // 1000; 10000 is the ignore region)."""
    vals = np.unique(id_map)
    vals = vals[vals != 0]
    h, w = id_map.shape
    if len(vals) == 0:
        return Detections.empty(h, w)
    bitmaps = id_map[None] == vals[:, None, None]
    classes = np.where(vals == IGNORE_ID, IGNORE, vals // 1000)
    return Detections.from_bitmaps(bitmaps, classes, ids=vals)


def detections_to_png(det: Detections) -> np.ndarray:
    """Detections with ids -> (H, W) uint16 instance map (overlaps: higher score wins)."""
    out = np.zeros((det.height, det.width), dtype=np.uint16)
    if len(det) == 0:
        return out
    if det.ids.max() > 65535 or det.ids.min() < 0:
        raise ValueError("ids must be within 0..65535 for a 16-bit PNG")
    bm = mk.make_disjoint(det.get_bitmaps(), det.scores)
    for k in range(len(det)):
        out[bm[k]] = det.ids[k]
    return out


def write_png(path, det: Detections) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), detections_to_png(det)):
        raise OSError(f"cannot write {path}")


def read_png_sequence(folder, name: str | None = None) -> Sequence:
    """instances/<seq>/*.png -> Sequence; frame index from the file name."""
    folder = Path(folder)
    files = sorted(folder.glob("*.png"))
    if not files:
        raise MOTSFormatError("no PNG files", folder)
    frames = {}
    h = w = None
    for f in files:
        if not f.stem.isdigit():
            raise MOTSFormatError("PNG name is not a frame number", f)
        m = read_png(f)
        if h is None:
            h, w = m.shape
        elif m.shape != (h, w):
            raise MOTSFormatError(f"size {m.shape} differs from the sequence's {(h, w)}", f)
        det = png_to_detections(m)
        if len(det):
            frames[int(f.stem)] = det
    n = max(int(f.stem) for f in files) + 1
    return Sequence(name or folder.name, h, w, frames, n)


# ---- seqmaps ---------------------------------------------------------------------------


def read_seqmap(path) -> dict[str, int]:
    """`seq empty first last` per line -> {seq: num_frames (last + 1)}."""
    path = Path(path)
    out = {}
    for ln, raw in enumerate(path.read_text().splitlines(), start=1):
        f = raw.split()
        if not f:
            continue
        if len(f) != 4:
            raise MOTSFormatError(f"expected 'seq empty first last', got {raw!r}", path, ln)
        try:
            first, last = int(f[2]), int(f[3])
        except ValueError:
            raise MOTSFormatError(f"first/last must be integers: {raw!r}", path, ln) from None
        if last < first:
            raise MOTSFormatError(f"last {last} < first {first}", path, ln)
        out[f[0]] = last + 1
    return out


def write_seqmap(path, seqs: dict[str, int]) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("".join(f"{s} empty 0 {n - 1}\n" for s, n in sorted(seqs.items())))


# ---- dataset layout --------------------------------------------------------------------


@dataclass
class KittiMOTSLayout:
    """Paths of a KITTI MOTS dataset root as downloaded (or as `motskit synth` writes it)."""

    root: Path

    def __post_init__(self):
        self.root = Path(self.root)

    @property
    def txt_dir(self) -> Path:
        return self.root / "instances_txt"

    @property
    def png_dir(self) -> Path:
        return self.root / "instances"

    @property
    def image_dir(self) -> Path:
        for cand in (self.root / "training" / "image_02", self.root / "image_02"):
            if cand.is_dir():
                return cand
        return self.root / "training" / "image_02"

    def sequences(self) -> list[str]:
        if self.txt_dir.is_dir():
            seqs = sorted(p.stem for p in self.txt_dir.glob("*.txt"))
        elif self.png_dir.is_dir():
            seqs = sorted(p.name for p in self.png_dir.iterdir() if p.is_dir())
        else:
            seqs = sorted(p.name for p in self.image_dir.iterdir() if p.is_dir()) if self.image_dir.is_dir() else []
        if not seqs:
            raise MOTSFormatError("no sequences found (expected instances_txt/, instances/ or training/image_02/)", self.root)
        return seqs

    def image_paths(self, seq: str) -> list[Path]:
        d = self.image_dir / seq
        files = sorted(p for p in d.glob("*") if p.suffix.lower() in (".png", ".jpg", ".jpeg"))
        if not files:
            raise MOTSFormatError("no images", d)
        return files

    def image_path(self, seq: str, t: int) -> Path:
        for ext in (".png", ".jpg"):
            p = self.image_dir / seq / f"{t:06d}{ext}"
            if p.exists():
                return p
        raise MOTSFormatError(f"no image for frame {t}", self.image_dir / seq, frame=t)

    def num_frames(self, seq: str) -> int:
        d = self.image_dir / seq
        if d.is_dir():
            return len(self.image_paths(seq))
        pd = self.png_dir / seq
        if pd.is_dir():
            return max(int(p.stem) for p in pd.glob("*.png")) + 1
        raise MOTSFormatError("cannot determine the sequence length (no images or PNGs)", d)

    def image_size(self, seq: str) -> tuple[int, int]:
        """(h, w) read from the first image of the sequence."""
        p = self.image_paths(seq)[0]
        img = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
        if img is None:
            raise MOTSFormatError("cannot read image", p)
        return int(img.shape[0]), int(img.shape[1])

    def load_gt(self, seq: str) -> Sequence:
        """Ground truth of one sequence, from txt if present, else from the PNGs."""
        txt = self.txt_dir / f"{seq}.txt"
        n = None
        if (self.image_dir / seq).is_dir():
            n = len(self.image_paths(seq))
        if txt.exists():
            s = read_txt(txt, num_frames=n, name=seq)
            if s.height == 0 and n is not None:
                s.height, s.width = self.image_size(seq)
            return s
        return read_png_sequence(self.png_dir / seq, name=seq)

    def read_image(self, seq: str, t: int) -> np.ndarray:
        """BGR uint8 (H, W, 3)."""
        p = self.image_path(seq, t)
        img = cv2.imread(str(p), cv2.IMREAD_COLOR)
        if img is None:
            raise MOTSFormatError("cannot read image", p, frame=t)
        return img
