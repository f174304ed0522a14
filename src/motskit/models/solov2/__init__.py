"""SOLOv2 instance segmentation (spec: shared/spec/solov2.md)."""

from motskit.models.solov2.checkpoint import load_segmenter, save_segmenter
from motskit.models.solov2.config import SOLOv2Config, preset
from motskit.models.solov2.model import SOLOv2, SOLOv2Output

__all__ = ["SOLOv2", "SOLOv2Config", "SOLOv2Output", "load_segmenter", "save_segmenter", "preset"]
