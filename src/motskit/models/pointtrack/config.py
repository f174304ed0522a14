"""Config dataclasses of the PointTrack embedder: point cloud, network, embedder, training.

Defaults follow shared/spec/pointtrack.md (1000 foreground + 500 environment points, 32-d
embedding, batch-hard triplet with margin 0.2, 24 tracks x 3 crops, Adam 2e-3) except where
the spec's §7 asks for an improvement (class-aware environment codes, per-sequence image
size in the box code). `cpu_points()` is the CPU default chosen from benchmarks/embed_points.py.
"""

from __future__ import annotations

from dataclasses import dataclass, field

# Fixed environment category codes (not learned), indexed by pixel label.
# 0..3 are PointTrack's config.py:category_embedding (0 background, 1 the target itself,
# 2 another instance of the same class, 3 unused); 4 and 5 are motskit's class-aware
# additions (another instance of another class, an ignore region), chosen far from the others.
LABEL_BACKGROUND = 0
LABEL_SELF = 1
LABEL_SAME_CLASS = 2
LABEL_OTHER_CLASS = 4
LABEL_IGNORE = 5
CATEGORY_CODES: tuple[tuple[float, float, float], ...] = (
    (0.94800, 0.45600, 0.16700),
    (0.10000, -0.10000, 0.10000),
    (0.54600, -0.61900, -2.63000),
    (-0.10000, 0.10000, -0.10000),
    (-1.50000, 1.20000, 0.80000),
    (0.00000, -1.40000, 1.60000),
)

# PointTrack's config.py:category_embedding exactly as it holds them (float32 values), used
# by the "pointtrack" point cloud layout (converted PointTrack weights were trained on them).
POINTTRACK_CATEGORY_CODES: tuple[tuple[float, float, float], ...] = (
    (0.9479751586914062, 0.4561353325843811, 0.16707628965377808),
    (0.1, -0.1, 0.1),
    (0.5455077290534973, -0.6193588972091675, -2.629554510116577),
    (-0.1, 0.1, -0.1),
)

# PointTrack's fixed box normaliser (x by 1242, y by 375), used when box_norm == "kitti".
KITTI_SIZE = (375, 1242)  # (h, w)


@dataclass
class PointCloudConfig:
    """How one instance's point cloud is formed (spec §1)."""

    n_fg: int = 1000  # foreground points (mask pixels), drawn with replacement
    n_env: int = 500  # environment points (grown box minus the mask), with replacement
    grow: float = 0.2  # box grown by int(grow * h) rows and int(grow * w) columns per side
    offset_scale: float = 128.0  # offsets to the centre of mass are divided by this
    class_aware: bool = True  # other-class instances / ignore get their own codes (else background)
    box_norm: str = "image"  # "image": divide the box by the sequence's size; "kitti": by 1242x375
    box_freqs: int = 8  # sin/cos frequencies per box value (4 * 8 * 2 = 64)
    shift_sigma: float = 0.001  # Gaussian jitter on offsets in training (0: off)
    # "motskit": the batched builder above (pointcloud.build_point_clouds); "pointtrack":
    # PointTrack's exact inputs (pointcloud_exact: crop end clipped to H-1 / W-1, centre of
    # the mask inside the crop, its category codes, inclusive box / 1242x375; class_aware,
    # box_norm are then not used). Set by `motskit convert --from pointtrack`.
    layout: str = "motskit"

    def __post_init__(self):
        if self.layout not in ("motskit", "pointtrack"):
            raise ValueError(f"layout must be 'motskit' or 'pointtrack', got {self.layout!r}")
        if self.n_fg < 1 or self.n_env < 1:
            raise ValueError(f"n_fg and n_env must be >= 1, got {self.n_fg}, {self.n_env}")
        if self.box_norm not in ("image", "kitti"):
            raise ValueError(f"box_norm must be 'image' or 'kitti', got {self.box_norm!r}")
        if self.grow < 0:
            raise ValueError(f"grow must be >= 0, got {self.grow}")

    @property
    def box_dim(self) -> int:
        return 4 * self.box_freqs * 2


@dataclass
class NetworkConfig:
    """The embedding network (spec §2). `num_classes` > 0 makes it class-conditioned."""

    emb_dim: int = 32
    box_dim: int = 64
    num_classes: int = 0  # one-hot class input appended to the fusion vector (0: none)
    negative_slope: float = 0.01  # LeakyReLU
    width: float = 1.0  # hidden channel multiplier (1.0: the spec's network; < 1 for small CPU models)


@dataclass
class EmbedderConfig:
    """Point cloud + network(s). mode: 'per_class' (one network per class, the paper's
    choice) or 'conditioned' (one network with a class input)."""

    classes: tuple = ("car", "pedestrian")
    mode: str = "per_class"
    points: PointCloudConfig = field(default_factory=PointCloudConfig)
    net: NetworkConfig = field(default_factory=NetworkConfig)

    def __post_init__(self):
        if self.mode not in ("per_class", "conditioned"):
            raise ValueError(f"mode must be 'per_class' or 'conditioned', got {self.mode!r}")
        if not self.classes:
            raise ValueError("classes must not be empty")
        self.classes = tuple(self.classes)


@dataclass
class TrainConfig:
    """`motskit train embed` (spec §3). Sequences empty: all of the root except `val`."""

    embedder: EmbedderConfig = field(default_factory=EmbedderConfig)
    train_sequences: tuple = ()
    val_sequences: tuple = ()
    tracks_per_batch: int = 24  # per class
    max_gap: int = 10  # g ~ U{1..max_gap} steps along the track
    min_track_len: int = 2  # tracks with fewer appearances are not sampled
    min_area: int = 20  # instances with fewer mask pixels are not sampled
    margin: float = 0.2
    lr: float = 2e-3
    weight_decay: float = 1e-4
    milestones: tuple = (20, 30)
    gamma: float = 0.1
    epochs: int = 35
    steps_per_epoch: int = 500
    max_minutes: float = 0.0  # wall-clock cap of the whole run incl. loading and validations (see train); 0: off
    seed: int = 0
    threads: int = 0  # torch threads per process (0: leave torch's default)
    tracker: str = "default"  # tracker preset or YAML used by validation
    val_metric: str = "IDS"  # IDS (lower is better) or AssA (higher is better)
    val_max_frames: int = 0  # per val sequence (0: all)
    frame_cache: int = 4000  # frames whose crops are kept in memory
    device: str = "cpu"


def cpu_points() -> PointCloudConfig:
    """CPU default point counts, chosen with benchmarks/embed_points.py on held-out synthetic
    crossing sequences: 128 + 64 gave 35 IDS at 13 ms/frame (20 objects) against 31 IDS at
    146 ms for 1000 + 500 and 123 IDS without embeddings; re-run with the acceptance sampler
    (results/embed_points.txt): 29 IDS at 128 + 64, 32..44 for the other counts (a few
    switches of noise from the sampled points), so 128 + 64 stays."""
    return PointCloudConfig(n_fg=128, n_env=64)
