"""motskit: real-time multi-object tracking and segmentation on monocular video."""

__version__ = "0.1.0"
