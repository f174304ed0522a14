"""motskit models: SOLOv2 and Spatial Embeddings segmenters, the PointTrack embedder.

`load_segmenter(path, device)` loads a segmenter checkpoint of either kind (see
motskit.models.segmenter)."""

from motskit.models.segmenter import KINDS, Segmenter, SOLOv2Segmenter, load_segmenter

__all__ = ["KINDS", "SOLOv2Segmenter", "Segmenter", "load_segmenter"]
