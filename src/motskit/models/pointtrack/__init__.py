"""PointTrack-style point-cloud embeddings (shared/spec/pointtrack.md): batched point clouds
on the device, the embedding network with global pooling, training with batch-hard
triplets, and the `Embedder` the tracker uses.

    from motskit.models.pointtrack import load_embedder, Embedder
"""

from motskit.models.pointtrack.config import EmbedderConfig, NetworkConfig, PointCloudConfig, TrainConfig
from motskit.models.pointtrack.embedder import Embedder, load_embedder, save_checkpoint
from motskit.models.pointtrack.network import EmbeddingModel, PointTrackNet
from motskit.models.pointtrack.pointcloud import PointClouds, RLEMasks, build_point_clouds

__all__ = ["Embedder", "EmbedderConfig", "EmbeddingModel", "NetworkConfig", "PointCloudConfig", "PointClouds",
           "PointTrackNet", "RLEMasks", "TrainConfig", "build_point_clouds", "load_embedder", "save_checkpoint"]
