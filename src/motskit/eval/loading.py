"""Read GT and result folders of KITTI MOTS txt for evaluation, with sequence lengths."""

from __future__ import annotations

from pathlib import Path

from motskit.data.containers import Sequence
from motskit.data.errors import MOTSFormatError
from motskit.data.kitti_mots import KittiMOTSLayout, read_seqmap, read_txt


def _gt_txt_dir(gt_dir: Path) -> tuple[Path, Path]:
    """(folder of <seq>.txt, dataset root next to it)."""
    if (gt_dir / "instances_txt").is_dir():
        return gt_dir / "instances_txt", gt_dir
    return gt_dir, gt_dir.parent


def _length_from_layout(root: Path, seq: str) -> int | None:
    lay = KittiMOTSLayout(root)
    if (lay.image_dir / seq).is_dir():
        return len(lay.image_paths(seq))
    pd = lay.png_dir / seq
    if pd.is_dir() and any(pd.glob("*.png")):
        return max(int(p.stem) for p in pd.glob("*.png") if p.stem.isdigit()) + 1
    return None


def load_for_eval(gt_dir, results_dir, seqmap=None, sequences=None,
                  progress: bool = False) -> tuple[dict[str, Sequence], dict[str, Sequence]]:
    """Load `<gt_dir>/<seq>.txt` (or a dataset root holding instances_txt/) and
    `<results_dir>/<seq>.txt` for every sequence of the seqmap (else every GT file).

    Sequence lengths: the seqmap when given; else the image (or instance PNG) folder of the
    dataset root next to the GT txt folder; else the last frame seen in GT or results + 1.
    Results must have the GT's image size. A missing result file is an error naming the
    sequence; an empty one is fine (no output). Every line is validated (see read_txt).
    """
    gt_dir, results_dir = Path(gt_dir), Path(results_dir)
    if not gt_dir.is_dir():
        raise MOTSFormatError("GT folder not found", gt_dir)
    if not results_dir.is_dir():
        raise MOTSFormatError("results folder not found", results_dir)
    txt_dir, root = _gt_txt_dir(gt_dir)
    lengths: dict[str, int | None]
    if seqmap is not None:
        lengths = dict(read_seqmap(seqmap))
        if not lengths:
            raise MOTSFormatError("seqmap lists no sequences", seqmap)
    else:
        seqs = sorted(p.stem for p in txt_dir.glob("*.txt"))
        if not seqs:
            raise MOTSFormatError("no <seq>.txt ground-truth files", txt_dir)
        lengths = {s: _length_from_layout(root, s) for s in seqs}
    if sequences is not None:
        unknown = sorted(set(sequences) - set(lengths))
        if unknown:
            raise MOTSFormatError(f"sequences not in the GT/seqmap: {', '.join(unknown)}", gt_dir)
        lengths = {s: lengths[s] for s in sequences}
    for seq in lengths:
        if not (txt_dir / f"{seq}.txt").is_file():
            raise MOTSFormatError(f"no ground truth for sequence {seq}", txt_dir / f"{seq}.txt")
        if not (results_dir / f"{seq}.txt").is_file():
            raise MOTSFormatError(f"no result file for sequence {seq} (an empty file means no output)",
                                  results_dir / f"{seq}.txt")
    gt, res = {}, {}
    items = sorted(lengths.items())
    if progress:
        from tqdm import tqdm

        items = tqdm(items, desc="reading", unit="seq")
    for seq, n in items:
        g = read_txt(txt_dir / f"{seq}.txt", num_frames=n, name=seq)
        size = (g.height, g.width) if g.height else None
        r = read_txt(results_dir / f"{seq}.txt", num_frames=n, size=size, with_scores=True, name=seq)
        if n is None:
            n = max(g.num_frames, r.num_frames)
            g.num_frames = r.num_frames = n
        if not g.height and r.height:
            g.height, g.width = r.height, r.width
        gt[seq], res[seq] = g, r
    return gt, res
