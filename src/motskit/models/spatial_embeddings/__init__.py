"""Spatial Embeddings (Neven et al. 2019), the segmenter of the original PointTrack
(shared/spec/spatial_embeddings.md): branched ERFNet, clustering, loss, segmenter."""

from motskit.models.spatial_embeddings.cluster import cluster, cluster_classes, coordinate_grid
from motskit.models.spatial_embeddings.config import SEConfig
from motskit.models.spatial_embeddings.network import BranchedERFNet
from motskit.models.spatial_embeddings.segmenter import (SESegmenter, load_se_segmenter, preprocess_images,
                                                         save_se_checkpoint)

__all__ = ["BranchedERFNet", "SEConfig", "SESegmenter", "cluster", "cluster_classes", "coordinate_grid",
           "load_se_segmenter", "preprocess_images", "save_se_checkpoint"]
