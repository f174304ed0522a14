"""Online multi-object tracking: per-class Hungarian association on embedding distance,
mask IoU and a centre-of-mass gate (PointTrack and the seed paper's modified rule), plus
offline tracklet stitching for tracking from files."""

from motskit.tracking.config import ClassParams, PRESETS, TrackerConfig, load_tracker_config
from motskit.tracking.stitch import stitch
from motskit.tracking.tracker import Tracker

__all__ = ["ClassParams", "PRESETS", "Tracker", "TrackerConfig", "load_tracker_config", "stitch"]
