"""Loading the learned stages for the pipeline and the commands. Checkpoints are read with
torch.load(weights_only=True) only; `trust=True` (the commands' --trust) allows a full
unpickle, with a warning."""

from __future__ import annotations

from pathlib import Path


def load_embedder(path, device: str = "cpu", trust: bool = False):
    """The PointTrack embedder of a motskit checkpoint ('bundled': the shipped weights)."""
    from motskit.pipeline import weights_path

    try:
        from motskit.models.pointtrack import load_embedder as _load
    except ImportError as e:  # pragma: no cover - broken install
        raise ValueError(f"--embedder needs motskit.models.pointtrack ({e}); "
                         "run without --embedder for geometry-only tracking") from None
    return _load(weights_path(str(path), "pointtrack"), device, trust=trust)


def load_pipeline_segmenter(path, device: str = "cpu"):
    """A segmenter with .predict(images, min_score) (motskit.models.load_segmenter when
    available, else the SOLOv2 loader). Segmenter checkpoints are always read
    weights_only; published files go through `motskit convert` (which has --trust)."""
    path = Path(path)
    try:
        from motskit.models import load_segmenter
    except ImportError:
        from motskit.models.solov2 import load_segmenter
    return load_segmenter(path, device)


def training_data(path, trust: bool = False) -> dict | None:
    """The training-data record a checkpoint carries (`training_data`: kind, source,
    command, ...), None if it has none."""
    from motskit.fileio import torch_load

    import warnings

    with warnings.catch_warnings():  # a --trust load already warned once
        warnings.simplefilter("ignore")
        ck = torch_load(path, "checkpoint", trust=trust)
    rec = ck.get("training_data") if isinstance(ck, dict) else None
    return rec if isinstance(rec, dict) else None


def synthetic_note(paths: dict, trust: bool = False) -> str | None:
    """One line for the user when any of the checkpoints {stage: path} records that it was
    trained on synthetic data only (the bundled weights do), else None."""
    synth = [stage for stage, p in paths.items() if p is not None and (training_data(p, trust) or {}).get("kind") == "synthetic"]
    if not synth:
        return None
    return (f"note: the {' and '.join(synth)} weights were trained on synthetic data only (motskit synth); "
            "on real video expect poor masks and ids. For real footage train on KITTI MOTS (`motskit train "
            "seg`, `motskit train embed`) or convert a published SOLOv2 checkpoint (`motskit convert`), "
            "then pass --segmenter / --embedder.")
