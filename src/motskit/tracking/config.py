"""Tracker configuration: one dataclass with per-class parameters, and the named presets.

Preset mechanism (one source of truth): the presets are defined here in code
(`PRESETS`, overrides of the dataclass defaults); `configs/tracker_<name>.yaml` in the
repository mirror them exactly (a test checks this). `load_tracker_config(name)` builds a
preset from code, so it works from any install; `load_tracker_config(path.yaml)` loads a
YAML file on top of the dataclass defaults (unknown keys are errors).

The similarity of detection i and track j (both of one class) is

    sim = emb_scale * (emb_offset - D(e_i, e_j)) + iou_weight * IoU(mask_i, mask_j)
          - centre_weight * |R(C_i) - predicted R(C_j)| / size_j

with D the Euclidean distance of the detection's embedding to the track's embedding memory
(EMA); without embeddings (on the detections or on any of the class's active tracks) D is
taken as 0: the distance term drops out, leaving its constant s * o. A pair is a candidate only when
sim > threshold, IoU >= min_iou and (if gate) it passes the centre-of-mass gate:
|R(C_i) - predicted R(C_j)| <= size_j * (gate_base + gate_growth * (gap - 1)),
size_j = sqrt(mask area), gap = frames since the track was last seen.
With birth_flow, a new track starts with the frame's image flow as its velocity (under
camera motion everything moves by about the same amount, so a track seen once is already
predicted where the flow takes it, and gated with gate_base; with flow_fallback it is also
gated and overlapped at its unmoved position in the next frame, as the flow is only a guess
for it). With coast_flow, tracks left unmatched are moved by the median prediction error of
the tracks just matched (what the camera's motion changed this frame), so a track occluded
while the camera turns or brakes is predicted where the rest of the scene went. With
cost_limit (geometry-only; emb_cost_limit with embeddings) a pair is assigned only if its
cost -sim is below the limit against both staying unmatched, so the Hungarian method never
forces a chain of poor valid pairs just to match one more row. The stitch_* parameters are offline only (tracking from
files, `motskit associate`; the streaming Tracker never reads them): see
motskit.tracking.stitch.

Embedding-aware rules (only when the detections and all of the class's matchable tracks
have embeddings; geometry-only tracking is unchanged by them): a pair with D > emb_max_dist
is never a candidate; a "close" pair (D <= emb_close) skips min_iou, the area-ratio gate and
the centre gate (or gets emb_close_gate times its limit), since appearance already says who
is who when masks are partial; tracks with an embedding stay matchable for reid_keep_alive
frames, past keep_alive by close pairs only; and with emb_cost_limit a pair is assigned only
if its cost -sim is below that limit (else both stay unmatched), so one new object cannot
push a chain of tracks onto the wrong detections just to be matched (the Hungarian method
otherwise matches as many pairs as it can).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

from motskit import config as cfgmod
from motskit.data.classes import CAR, PEDESTRIAN


@dataclass
class ClassParams:
    """Association and lifecycle parameters of one class."""

    # similarity: s * (o - D) + w * IoU - centre_weight * normalised centre distance
    emb_scale: float = 1.0
    emb_offset: float = 0.0
    iou_weight: float = 1.0
    centre_weight: float = 0.0
    threshold: float = 0.0  # a pair is a candidate only if sim > threshold
    cost_limit: float = 0.0  # without embeddings: pairs must cost (-sim) less than this vs both staying unmatched (0: off)
    min_iou: float = 0.0  # ... and IoU >= min_iou
    min_iou_max_gap: int = 0  # apply min_iou only to tracks last seen <= this many frames ago (0: all)
    # centre-of-mass gate (the seed paper's movement limit), in units of sqrt(mask area)
    gate: bool = False
    gate_base: float = 1.0  # limit for a gap of 1 frame
    gate_growth: float = 0.5  # added per further frame of gap
    gate_new: float = 0.0  # gate_base for tracks seen once (velocity unknown); 0: gate_base
    gate_max_area_ratio: float = 0.0  # reject pairs whose areas differ by more (0: off)
    # constant-velocity model of centre and scale
    motion: bool = False  # predict the centre (gate) forward by velocity * gap
    iou_motion: bool = False  # IoU against the last mask shifted by velocity * gap
    velocity_momentum: float = 0.5  # EMA weight of the old velocity
    max_predict_gap: int = 30  # prediction is frozen beyond this many frames
    # new tracks start with the image flow as velocity: the median displacement of the class's
    # tracks matched in this frame and seen in the previous one, if there are >= birth_flow of
    # them (0: off; the velocity stays unknown until the second hit and gate_new applies)
    birth_flow: int = 0
    # coasting tracks follow the camera: when >= coast_flow tracks of the class seen in the
    # previous frame are matched, the median error of their constant-velocity predictions (what
    # the camera's own motion changed this frame) moves the prediction of every track left
    # unmatched, and coast_flow_velocity times it is added to their velocity (0: off)
    coast_flow: int = 0
    coast_flow_velocity: float = 0.0
    # a track born in the previous frame moves at the flow's guess (birth_flow), not at a
    # velocity of its own: it is also gated and overlapped at its last position, the closer
    # distance and the larger IoU counting
    flow_fallback: bool = False
    # lifecycle
    keep_alive: int = 30  # unmatched tracks stay matchable this many frames
    birth_score: float = 0.0  # unmatched detections start a track if score >= this
    match_score: float = 0.0  # detections below this score are ignored altogether
    min_hits: int = 1  # a new track is reported (and gets an id) after this many hits
    emb_momentum: float = 0.0  # track embedding EMA weight of the old value (0: last only)
    # embedding-aware rules: used only when the detections and all of the class's matchable
    # tracks carry embeddings (geometry-only tracking never sees them)
    emb_max_dist: float = 0.0  # pairs whose embedding distance D exceeds this are never matched (0: off)
    emb_close: float = 0.0  # a pair with D <= this is "close": skips min_iou and the area-ratio gate (0: off)
    emb_close_gate: float = 0.0  # close pairs get the centre gate's limit times this (0: no gate for them)
    emb_cost_limit: float = 0.0  # pairs must cost (-sim) less than this vs both staying unmatched (0: off)
    reid_keep_alive: int = 0  # tracks with an embedding stay matchable this long, past keep_alive only by close pairs
    # offline stitching (motskit.tracking.stitch; tracking from files only, the streaming
    # Tracker never uses these): a track that ends is joined to one of the class that starts
    # at most stitch_max_gap frames later when each one's end extrapolates onto the other's
    stitch_max_gap: int = 0  # 0: off
    stitch_gate: float = 1.0  # allowed extrapolation error (in sqrt(mask area)) at a gap of 1 frame
    stitch_gate_growth: float = 0.25  # added per further frame of gap
    stitch_fit: int = 5  # observations of each track's end / start that give its velocity
    stitch_area_ratio: float = 2.0  # areas of end and start may differ by at most this factor (0: any)
    stitch_flow: int = 3  # camera-motion correction from >= this many tracks per frame (0: off)


@dataclass
class TrackerConfig:
    """All tracker parameters. Class 10 (ignore) is never tracked."""

    car: ClassParams = field(default_factory=ClassParams)
    pedestrian: ClassParams = field(default_factory=ClassParams)

    def params(self, cls: int) -> ClassParams:
        if cls == CAR:
            return self.car
        if cls == PEDESTRIAN:
            return self.pedestrian
        raise ValueError(f"class {cls} is not tracked (only 1 car, 2 pedestrian)")


# PointTrack's TrackHelper (spec §4): per-class s, o, w, t; keep-alive 30; immediate birth;
# last embedding and last mask only; no gate, no motion.
_PT_CAR = dict(emb_scale=1.0091, emb_offset=8.8102, iou_weight=0.74, threshold=0.8166, keep_alive=30)
_PT_PED = dict(emb_scale=1.3438, emb_offset=9.4471, iou_weight=0.54, threshold=0.4799, keep_alive=30)

# The seed paper (spec §6): S = -D + alpha * IoU with PointTrack's values in that form
# (alpha = w/s, threshold = t/s - o), plus a centre-of-mass movement limit between
# adjacent frames, normalised by object size; no motion model, no gap scaling.
_PAPER_CAR = dict(emb_scale=1.0, emb_offset=0.0, iou_weight=0.74 / 1.0091,
                  threshold=0.8166 / 1.0091 - 8.8102, keep_alive=30,
                  gate=True, gate_base=1.0, gate_growth=0.0)
_PAPER_PED = dict(emb_scale=1.0, emb_offset=0.0, iou_weight=0.54 / 1.3438,
                  threshold=0.4799 / 1.3438 - 9.4471, keep_alive=30,
                  gate=True, gate_base=1.0, gate_growth=0.0)

# motskit's default: the paper's form plus a gap-scaled gate around a constant-velocity
# prediction (wider for tracks seen once), IoU against the motion-shifted mask (cars must
# overlap it), a small centre-distance term, an embedding EMA, a birth score and a shorter
# keep-alive. Tuned geometry-only with benchmarks/association.py on its TUNE sequences
# (car 0000-0005, pedestrian 0000, 0002-0004); the reported numbers use the others.
_DEF_COMMON = dict(emb_scale=1.0, emb_offset=0.0, gate=True, motion=True, iou_motion=True,
                   velocity_momentum=0.5, emb_momentum=0.8, centre_weight=0.1,
                   gate_base=1.0, gate_growth=0.1, gate_new=2.0, birth_score=0.5, min_hits=1,
                   keep_alive=8,
                   # with embeddings (the bundled synthetic embedder: same object ~0.3 apart
                   # frame to frame, 95th percentile 0.85; other objects of the class ~2.3,
                   # 5th percentile 1.3): pairs beyond D = 2 are vetoed; "close" pairs, D <= 1,
                   # skip the gate, min_iou and area ratio (partial masks of occluded objects
                   # move their centre and area) and re-identify tracks unseen up to 60
                   # frames; a pair is taken only if its cost -sim is below 2.5 (else both
                   # stay unmatched). First tuned on GT masks of `motskit synth --scenario
                   # crossing --seed 202`, with emb_close 2; on the bundled segmenter's own
                   # detections (long driving sequences, 4 x 150 frames, ego-prob 0.5) that let
                   # wrong pairs skip the gate: emb_close 1 gave mean HOTA 34.7 -> 39.2 (seed 5)
                   # and 40.0 -> 47.0 (seed 6), where it was chosen, and 36.7 -> 41.7 on seed 7
                   # (geometry only: 37.5, 41.5, 39.2); crossing GT masks: AssA 0.898 -> 0.913
                   # (seed 202), 0.858 -> 0.898 (seed 101), IDS 41 -> 154 and 55 -> 137.
                   emb_max_dist=2.0, emb_close=1.0, emb_close_gate=0.0, emb_cost_limit=2.5,
                   reid_keep_alive=60,
                   # offline (motskit associate): tracks that end are joined to tracks starting
                   # 1-3 frames later when both extrapolate onto each other. Geometry only, on
                   # the TUNE sequences: cars 74.44 -> 74.57 HOTA (IDS 234 -> 211), pedestrians
                   # 64.54 -> 64.70; longer gaps join more wrong pairs than right ones (max gap
                   # 10: cars 73.92, 32 right / 36 wrong / 14 false-positive joins)
                   stitch_max_gap=3)
# Cars (re-tuned geometry-only on the same TUNE sequences): new tracks start with the
# frame's image flow as velocity (birth_flow), a tighter overlap rule (min_iou 0.05 against
# the motion-shifted mask), no centre term, a gate that does not grow with the gap,
# keep-alive 10 (the benchmark's occlusion gaps reach 10 frames), and a cost limit (pairs are
# never forced: the Hungarian method on a square-ish matrix otherwise takes a chain of poor
# valid pairs rather than leave one row unmatched). Tune-set HOTA 69.88 -> 74.27
# (oracle 78.50). Then coast_flow 3: unmatched tracks are moved by the frame's median
# prediction error of the tracks just matched (camera motion; position only: carrying it
# into the velocity lost 0.4-0.7 HOTA on the tune set): tune HOTA 73.97 -> 74.09; with it the
# velocity EMA goes back to the common 0.5 (0.3 / 0.4 / 0.5: 74.09 / 74.44 / 74.44).
# Then flow_fallback: most misses of tracks born in the previous frame were tracks the flow's
# guess sent the wrong way (the unmoved mask was within the gate); tune HOTA 74.44 -> 74.61,
# IDS 234 -> 208 (report sequences: 69.45 -> 69.54, IDS 1025 -> 924). Looser rules all lost
# on both splits: a second, distance-only stage for tracks lost >= 2 frames (wide gate; also
# only for tracks with >= 10 hits), gating lost tracks at their last position too, a gate
# sized by the larger of track and detection, a speed term in the gate, a gate that does not
# shrink with the predicted scale, min_iou 0.02 / 0, max_predict_gap 3 / 5, velocity
# momentum 0.7: they recover some fragmented tracks but join more wrong pairs (report HOTA
# 67.5-69.3).
_DEF_CAR = dict(_DEF_COMMON, iou_weight=0.74 / 1.0091, threshold=0.8166 / 1.0091 - 8.8102,
                min_iou=0.05, gate_max_area_ratio=0.0, birth_flow=3, keep_alive=10, gate_growth=0.0,
                centre_weight=0.0, cost_limit=0.05, coast_flow=3, flow_fallback=True)
_DEF_PED = dict(_DEF_COMMON, iou_weight=0.54 / 1.3438, threshold=0.4799 / 1.3438 - 9.4471,
                min_iou=0.0, gate_max_area_ratio=3.0)

PRESETS: dict[str, dict] = {
    "pointtrack": {"car": _PT_CAR, "pedestrian": _PT_PED},
    "paper": {"car": _PAPER_CAR, "pedestrian": _PAPER_PED},
    "default": {"car": _DEF_CAR, "pedestrian": _DEF_PED},
}


def preset(name: str) -> TrackerConfig:
    if name not in PRESETS:
        raise ValueError(f"unknown tracker preset {name!r}; known: {sorted(PRESETS)}")
    return cfgmod.from_dict(TrackerConfig, PRESETS[name], f"preset {name}")


def load_tracker_config(name_or_path: str | Path | None = "default", overrides: dict | None = None) -> TrackerConfig:
    """A preset name (`pointtrack`, `paper`, `default`) or a YAML file path -> TrackerConfig.

    A YAML file may start from a preset with a top-level `preset: NAME` key; its other
    keys override that preset (or the dataclass defaults when absent).
    """
    if name_or_path is None:
        name_or_path = "default"
    s = str(name_or_path)
    if s in PRESETS:
        data = {k: dict(v) for k, v in PRESETS[s].items()}
        where = f"preset {s}"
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
        data = {}
        if base is not None:
            if base not in PRESETS:
                raise ValueError(f"{p}: unknown preset {base!r}; known: {sorted(PRESETS)}")
            data = {k: dict(v) for k, v in PRESETS[base].items()}
        data = cfgmod._deep_update(data, loaded)
        where = str(p)
    if overrides:
        data = cfgmod._deep_update(data, overrides)
    cfg = cfgmod.from_dict(TrackerConfig, data, where)
    for name in ("car", "pedestrian"):
        cp = getattr(cfg, name)
        if isinstance(cp, dict):  # nested keys given without a dataclass annotation match
            setattr(cfg, name, cfgmod.from_dict(ClassParams, cp, f"{where}.{name}"))
        validate(getattr(cfg, name), f"{where}.{name}")
    return cfg


def validate(p: ClassParams, where: str) -> None:
    if p.keep_alive < 0:
        raise ValueError(f"{where}: keep_alive must be >= 0, got {p.keep_alive}")
    if p.min_hits < 1:
        raise ValueError(f"{where}: min_hits must be >= 1, got {p.min_hits}")
    for k in ("emb_momentum", "velocity_momentum"):
        v = getattr(p, k)
        if not 0.0 <= v < 1.0:
            raise ValueError(f"{where}: {k} must be in [0, 1), got {v}")
    for k in ("emb_max_dist", "emb_close", "emb_close_gate", "emb_cost_limit", "cost_limit"):
        if getattr(p, k) < 0:
            raise ValueError(f"{where}: {k} must be >= 0, got {getattr(p, k)}")
    if p.birth_flow < 0:
        raise ValueError(f"{where}: birth_flow must be >= 0, got {p.birth_flow}")
    if p.coast_flow < 0:
        raise ValueError(f"{where}: coast_flow must be >= 0, got {p.coast_flow}")
    if not 0.0 <= p.coast_flow_velocity <= 1.0:
        raise ValueError(f"{where}: coast_flow_velocity must be in [0, 1], got {p.coast_flow_velocity}")
    if p.reid_keep_alive < 0:
        raise ValueError(f"{where}: reid_keep_alive must be >= 0, got {p.reid_keep_alive}")
    if p.reid_keep_alive > p.keep_alive and p.emb_close <= 0:
        raise ValueError(f"{where}: reid_keep_alive > keep_alive needs emb_close > 0 (re-identification is by close pairs only)")
    if p.stitch_max_gap < 0 or p.stitch_fit < 1 or p.stitch_flow < 0:
        raise ValueError(f"{where}: stitch_max_gap and stitch_flow must be >= 0 and stitch_fit >= 1, got "
                         f"{p.stitch_max_gap}, {p.stitch_flow}, {p.stitch_fit}")
    if p.stitch_gate < 0 or p.stitch_gate_growth < 0 or p.stitch_area_ratio < 0:
        raise ValueError(f"{where}: stitch_gate, stitch_gate_growth and stitch_area_ratio must be >= 0")
    if 0 < p.stitch_area_ratio < 1:
        raise ValueError(f"{where}: stitch_area_ratio must be 0 (off) or >= 1, got {p.stitch_area_ratio}")
    if p.gate and p.gate_base <= 0:
        raise ValueError(f"{where}: gate_base must be > 0 when gate is on")


def preset_yaml(name: str) -> str:
    """The YAML text that configs/tracker_<name>.yaml holds (full config, all fields)."""
    return (f"# motskit tracker preset '{name}' (mirrors motskit.tracking.config.PRESETS;\n"
            f"# regenerate with motskit.tracking.config.preset_yaml)\n" + cfgmod.dump_yaml(preset(name)))


def to_dict(cfg: TrackerConfig) -> dict:
    return dataclasses.asdict(cfg)
