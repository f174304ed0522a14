"""Tracker configuration: nested dataclasses with bounds on their fields, and the presets.

Per class are only the similarity of a pair (PointTrack fitted it per class, spec §4) and the
recovery stage's gate (chosen per class on the TUNE data: benchmarks/results/tuning/); every
other rule is one rule for both classes. For a detection i and a track j of one class:

    sim = s * (o - D(e_i, e_j)) + w * IoU(mask_i, reference mask of j)

D is the embedding distance to the track's memory (taken as 0 without embeddings), the
reference mask is the track's last mask moved to its prediction (or, for the recovery stage,
left at its last observation). A pair is a candidate only when sim > threshold and it passes
the gates (normalised centre distance, area ratio, embedding rules); see
motskit.tracking.stages for the stages and motskit.tracking.motion for the motion model.

Presets live here in code (`PRESETS`, overrides of the defaults); configs/tracker_<name>.yaml
mirror them exactly (a test checks this). Bounds are declared in field metadata
(`metadata={"bounds": (lo, hi)}`, inclusive, None = open) and checked by `validate`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

from motskit import config as cfgmod
from motskit.data.classes import CAR, PEDESTRIAN


def _f(default, lo=None, hi=None):
    return field(default=default, metadata={"bounds": (lo, hi)})


@dataclass
class ClassSimilarity:
    """The per-class rules: PointTrack's sim = s * (o - D) + w * IoU (candidates need sim > t),
    and the recovery stage's gate."""

    emb_scale: float = _f(1.0, 0.0)  # s
    emb_offset: float = _f(0.0)  # o
    iou_weight: float = _f(1.0, 0.0)  # w
    threshold: float = _f(0.0)  # t
    recovery: float = _f(0.0, 0.0)  # recovery stage: centre distance <= this * size at the last observation (0: no such stage)


@dataclass
class Gate:
    centre: float = _f(0.0, 0.0)  # centre distance <= this * predicted size (0: no gate)
    new: float = _f(0.0, 0.0)  # `centre` for tracks without a velocity yet (0: same as centre)
    area_ratio: float = _f(0.0, 0.0)  # areas differ from the predicted one by at most this factor (0: off; else >= 1)


@dataclass
class Motion:
    predict: bool = False  # constant velocity of centre and log size; IoU against the shifted mask
    momentum: float = _f(0.5, 0.0, 0.999)  # per-frame weight of the old velocity
    cmc_min_tracks: int = _f(0, 0)  # camera motion from >= this many tracks matched first (0: off)


@dataclass
class Appearance:
    """Used only when the detections and all candidate tracks carry embeddings."""

    momentum: float = _f(0.0, 0.0, 0.999)  # embedding memory EMA weight of the old value (0: last)
    max_dist: float = _f(0.0, 0.0)  # pairs with D > this are never matched (0: off)
    close: float = _f(0.0, 0.0)  # pairs with D <= this skip the geometric gates (0: off)
    cost_limit: float = _f(0.0, 0.0)  # with embeddings: a pair must cost (-sim) less than this (0: off)
    reid_keep_alive: int = _f(0, 0)  # lost tracks with embeddings kept this long, past keep_alive for close pairs only


@dataclass
class Lifecycle:
    keep_alive: int = _f(30, 0)  # a lost track stays matchable this many frames
    birth_score: float = _f(0.0, 0.0, 1.0)  # below: matched only after the others, never born (ByteTrack)
    min_hits: int = _f(1, 1)  # a track is reported (and gets an id) from this many hits on
    lost_per_hit: float = _f(0.0, 0.0)  # a lost track is kept at most this many frames per hit (0: off)


@dataclass
class StitchConfig:
    """Offline only (motskit.tracking.stitch); the streaming Tracker never reads it."""

    max_gap: int = _f(0, 0)  # join a track ending to one starting <= this many frames later (0: off)
    gate: float = _f(1.0, 0.0)  # allowed extrapolation error in sizes at a gap of 1 frame
    growth: float = _f(0.25, 0.0)  # added per further frame of gap
    fit: int = _f(5, 1)  # observations of each end that give its velocity
    area_ratio: float = _f(2.0, 0.0)  # areas of end and start differ by at most this factor (0: any)
    min_flow: int = _f(3, 0)  # camera-motion correction from >= this many tracks per frame (0: off)


@dataclass
class TrackerConfig:
    """All tracker parameters. Class 10 (ignore) is never tracked."""

    car: ClassSimilarity = field(default_factory=ClassSimilarity)
    pedestrian: ClassSimilarity = field(default_factory=ClassSimilarity)
    gate: Gate = field(default_factory=Gate)
    motion: Motion = field(default_factory=Motion)
    appearance: Appearance = field(default_factory=Appearance)
    lifecycle: Lifecycle = field(default_factory=Lifecycle)
    stitch: StitchConfig = field(default_factory=StitchConfig)

    def params(self, cls: int) -> ClassSimilarity:
        if cls == CAR:
            return self.car
        if cls == PEDESTRIAN:
            return self.pedestrian
        raise ValueError(f"class {cls} is not tracked (only 1 car, 2 pedestrian)")

    def horizon(self, has_embedding: bool) -> int:
        """Frames a lost track is kept: keep_alive, or reid_keep_alive with an embedding."""
        if has_embedding and self.appearance.close > 0:
            return max(self.lifecycle.keep_alive, self.appearance.reid_keep_alive)
        return self.lifecycle.keep_alive


def leaf_count(cfg_or_cls, skip=("stitch",)) -> int:
    """Number of leaf parameters (nested dataclasses counted through; `skip` top-level fields)."""
    n = 0
    for f in dataclasses.fields(cfg_or_cls):
        if f.name in skip:
            continue
        t = f.default_factory if f.default_factory is not dataclasses.MISSING else None
        n += leaf_count(t, ()) if t is not None and dataclasses.is_dataclass(t) else 1
    return n


# PointTrack's TrackHelper (spec §4): per-class s, o, w, t; keep-alive 30; immediate birth;
# last embedding and last mask only; no gate, no motion.
_PT = {"car": dict(emb_scale=1.0091, emb_offset=8.8102, iou_weight=0.74, threshold=0.8166),
       "pedestrian": dict(emb_scale=1.3438, emb_offset=9.4471, iou_weight=0.54, threshold=0.4799),
       "lifecycle": dict(keep_alive=30)}

# The seed paper (spec §6): S = -D + alpha * IoU with PointTrack's values in that form
# (alpha = w/s, threshold = t/s - o), plus a size-normalised centre-of-mass limit between
# adjacent frames; no motion model, no gap scaling.
_PAPER_SIM = {"car": dict(emb_scale=1.0, emb_offset=0.0, iou_weight=0.74 / 1.0091, threshold=0.8166 / 1.0091 - 8.8102),
              "pedestrian": dict(emb_scale=1.0, emb_offset=0.0, iou_weight=0.54 / 1.3438,
                                 threshold=0.4799 / 1.3438 - 9.4471)}
_PAPER = dict(_PAPER_SIM, gate=dict(centre=1.0), lifecycle=dict(keep_alive=30))

# motskit's default: the paper's similarity plus motion, camera-motion compensation, ByteTrack's
# low-score stage and OC-SORT's recovery stage; values chosen by benchmarks/tune_tracker.py on
# the TUNE sequences only (trials in benchmarks/results/tuning/).
_DEFAULT = dict(
    car=dict(_PAPER_SIM["car"], recovery=0.5),
    pedestrian=dict(_PAPER_SIM["pedestrian"], recovery=1.0),
    gate=dict(centre=0.8, new=1.5, area_ratio=3.0),
    motion=dict(predict=True, momentum=0.5, cmc_min_tracks=3),
    # embedding scale of the bundled synthetic embedder: same object ~0.3 apart, others ~2.3
    appearance=dict(momentum=0.8, max_dist=2.0, close=1.0, cost_limit=2.5, reid_keep_alive=60),
    lifecycle=dict(keep_alive=8, birth_score=0.5, min_hits=1, lost_per_hit=3.0),
    stitch=dict(max_gap=3),
)

PRESETS: dict[str, dict] = {"pointtrack": _PT, "paper": _PAPER, "default": _DEFAULT}


def _check_bounds(obj, where: str) -> None:
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        if dataclasses.is_dataclass(v):
            _check_bounds(v, f"{where}.{f.name}")
            continue
        lo, hi = f.metadata.get("bounds", (None, None))
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            continue
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            raise ValueError(f"{where}.{f.name}: {v} outside [{lo}, {hi}]")


def validate(cfg: TrackerConfig, where: str) -> None:
    _check_bounds(cfg, where)
    if 0 < cfg.gate.area_ratio < 1:
        raise ValueError(f"{where}.gate.area_ratio must be 0 (off) or >= 1, got {cfg.gate.area_ratio}")
    if 0 < cfg.stitch.area_ratio < 1:
        raise ValueError(f"{where}.stitch.area_ratio must be 0 (off) or >= 1, got {cfg.stitch.area_ratio}")


def _build(data: dict, where: str) -> TrackerConfig:
    cfg = cfgmod.from_dict(TrackerConfig, data, where)
    validate(cfg, where)
    return cfg


def preset(name: str) -> TrackerConfig:
    if name not in PRESETS:
        raise ValueError(f"unknown tracker preset {name!r}; known: {sorted(PRESETS)}")
    return _build(PRESETS[name], f"preset {name}")


def _copy(d: dict) -> dict:
    return {k: _copy(v) if isinstance(v, dict) else v for k, v in d.items()}


def load_tracker_config(name_or_path: str | Path | None = "default", overrides: dict | None = None) -> TrackerConfig:
    """A preset name (`pointtrack`, `paper`, `default`) or a YAML file path -> TrackerConfig.

    A YAML file may start from a preset with a top-level `preset: NAME` key; its other
    keys override that preset (or the dataclass defaults when absent).
    """
    s = "default" if name_or_path is None else str(name_or_path)
    if s in PRESETS:
        data, where = _copy(PRESETS[s]), f"preset {s}"
    else:
        p = Path(s)
        if not p.exists():
            raise ValueError(f"{s}: neither a tracker preset ({', '.join(sorted(PRESETS))}) nor an existing YAML file")
        import yaml

        try:
            loaded = yaml.safe_load(p.read_text()) or {}
        except yaml.YAMLError as e:
            raise ValueError(f"{p}: invalid YAML: {e}") from None
        if not isinstance(loaded, dict):
            raise ValueError(f"{p}: top level must be a mapping")
        base = loaded.pop("preset", None)
        if base is not None and base not in PRESETS:
            raise ValueError(f"{p}: unknown preset {base!r}; known: {sorted(PRESETS)}")
        data = cfgmod._deep_update(_copy(PRESETS[base]) if base else {}, loaded)
        where = str(p)
    if overrides:
        data = cfgmod._deep_update(data, overrides)
    return _build(data, where)


def preset_yaml(name: str) -> str:
    """The YAML text that configs/tracker_<name>.yaml holds (full config, all fields)."""
    return (f"# motskit tracker preset '{name}' (mirrors motskit.tracking.config.PRESETS;\n"
            f"# regenerate with motskit.tracking.config.preset_yaml)\n" + cfgmod.dump_yaml(preset(name)))


def to_dict(cfg: TrackerConfig) -> dict:
    return dataclasses.asdict(cfg)


def diff(cfg: TrackerConfig, base: TrackerConfig) -> dict:
    """{dotted key: value} where cfg differs from base."""
    out = {}

    def walk(a, b, pre):
        for k, v in a.items():
            if isinstance(v, dict):
                walk(v, b[k], f"{pre}{k}.")
            elif v != b[k]:
                out[pre + k] = v
    walk(to_dict(cfg), to_dict(base), "")
    return out
