"""Online multi-object tracking: per-class Hungarian association in named stages on embedding
distance, mask IoU and a centre-of-mass gate around a motion prediction (PointTrack and the
seed paper's rules are presets), plus offline tracklet stitching for tracking from files."""

from motskit.tracking.config import PRESETS, ClassSimilarity, TrackerConfig, load_tracker_config
from motskit.tracking.stitch import stitch
from motskit.tracking.tracker import Tracker

__all__ = ["ClassSimilarity", "PRESETS", "Tracker", "TrackerConfig", "load_tracker_config", "stitch"]
