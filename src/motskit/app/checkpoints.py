"""Loading the learned stages for the pipeline and the commands. Checkpoints are read with
torch.load(weights_only=True) only; `trust=True` (the commands' --trust) allows a full
unpickle, with a warning."""

from __future__ import annotations

from pathlib import Path


def resolve(spec, role: str) -> Path:
    """A --segmenter / --embedder value -> checkpoint path: 'bundled' (the shipped weights), an
    existing file, or a model zoo name (motskit.app.zoo; fetched and converted on first use)."""
    from motskit.app.zoo import resolve_weights
    from motskit.pipeline import bundled_weights

    if str(spec).lower() == "bundled":
        return bundled_weights("solov2" if role == "segmenter" else "pointtrack")
    return Path(resolve_weights(str(spec), role=role))


def load_embedder(spec, device: str = "cpu", trust: bool = False):
    """The PointTrack embedder of a checkpoint (see `resolve`)."""
    from motskit.models.pointtrack import load_embedder as _load

    return _load(resolve(spec, "embedder"), device, trust=trust)


def load_pipeline_segmenter(spec, device: str = "cpu"):
    """A segmenter with .predict(images, min_score) (motskit.models.load_segmenter: SOLOv2 or
    Spatial Embeddings). Segmenter checkpoints are always read weights_only; published files
    go through `motskit convert` (which has --trust) or the model zoo."""
    from motskit.models import load_segmenter

    return load_segmenter(resolve(spec, "segmenter"), device)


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
            "seg`, `motskit train embed`) or fetch a published model (`motskit weights list`, `motskit "
            "weights get NAME`), then pass --segmenter / --embedder.")
