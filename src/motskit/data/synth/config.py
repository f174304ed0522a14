"""Configuration of the synthetic KITTI-MOTS-like generator (`motskit synth`)."""

from __future__ import annotations

from dataclasses import dataclass

SCENARIOS = ("default", "crossing", "mixed")


@dataclass
class SynthConfig:
    """Knobs of `motskit.data.synth.generate`.

    Scene and camera
        width, height: image size (KITTI: 1242x375). The camera looks down a street from
        1.65 m above the road (KITTI's rig), focal length 0.58*width, horizon at
        `horizon` * height; objects stand on the ground plane, so lower = nearer = larger.
        fps: frames per second that speeds (m/s) are converted with (KITTI: 10).
        ego_prob: probability that a sequence is driven: the camera moves forward at a
        speed drawn from ego_speed (m/s); the ground, parked cars, standing people and
        roadside occluders flow towards the camera (the road is a warped ground texture,
        the skyline stays). Driven sequences have no facades and no scripted passes behind
        occluders (occlusions come from traffic and roadside objects). 0 = static camera.
    Content
        sequences, frames: how many sequences and frames per sequence.
        density: scales every traffic stream's arrival rate and the parked/standing counts
        (1.0 gives roughly 8-12 annotated objects and one ignore region per frame at
        1242x375, cars somewhat more than pedestrians; KITTI MOTS has ~5).
        car_fraction: mean share of the moving traffic that is cars (rest pedestrians);
        each sequence draws its own mix around it.
        speed_scale: multiplies all speeds.
        occluder_prob: probability of each of up to `max_occluders` static occluders
        (parked truck, advertising pillar, wall/hedge, tree, pole) in a sequence; every
        large occluder gets an object scripted to pass fully behind it and come back.
        crossings: scripted pairs of objects crossing each other (different depths) per
        default sequence.
    Scenario
        "default": street traffic as above.
        "crossing": held-out sequences for appearance embeddings: besides the usual traffic,
        `crossing_pairs` pairs of SAME-class objects with (almost) the same size, depth
        and speed but clearly different colour and texture walk/drive towards each other,
        overlap and either pass each other ("pass", they swap sides) or meet and turn back
        ("bounce").
        Geometry and motion alone cannot tell them apart; appearance can. The events (GT
        ids, frame of contact, kind) are listed in events.json.
        "mixed": train sequences are "default", val sequences are "crossing".
    Annotation
        min_height_frac: objects whose full projected height is below this fraction of the
        image height are written as the ignore region (class 10, id 10000), as KITTI MOTS
        does for far objects.
        min_visible_frac: objects with fewer visible pixels than this fraction of the image
        area (at least 4 px) -- far, heavily occluded or cut by the border -- also go to
        the ignore region (small_policy "ignore") or to background (small_policy "drop").
    Appearance
        backgrounds: a folder of real frames (png/jpg) used as backgrounds instead of the
        drawn street (one per sequence, resized to the image size).
        noise_sigma: per-frame sensor noise (grey levels); lighting_jitter: amplitude of the
        slow per-object brightness change; blur_sigma: optics blur of the final frame.
    Output
        val_fraction: share of sequences (the last ones) listed in val.seqmap.
        seed: everything is drawn from numpy generators seeded by (seed, sequence index).
        png_compression: zlib level of the PNGs (1: fast; files are standard PNG).
    """

    width: int = 1242
    height: int = 375
    frames: int = 100
    sequences: int = 4
    seed: int = 0
    fps: float = 10.0
    horizon: float = 0.47
    density: float = 1.0
    car_fraction: float = 0.6
    speed_scale: float = 1.0
    occluder_prob: float = 0.85
    max_occluders: int = 2
    crossings: int = 1
    scenario: str = "default"
    crossing_pairs: int = 3
    ego_prob: float = 0.0
    ego_speed: tuple[float, float] = (4.0, 10.0)
    min_height_frac: float = 0.055
    min_visible_frac: float = 1.5e-4
    small_policy: str = "ignore"
    backgrounds: str | None = None
    noise_sigma: float = 3.0
    lighting_jitter: float = 0.06
    blur_sigma: float = 0.6
    val_fraction: float = 0.25
    png_compression: int = 1

    def __post_init__(self):
        if self.width < 32 or self.height < 24:
            raise ValueError(f"image size {self.width}x{self.height} too small (min 32x24)")
        if self.frames < 1 or self.sequences < 1:
            raise ValueError("frames and sequences must be >= 1")
        if self.sequences > 10000:
            raise ValueError("at most 10000 sequences (4-digit names)")
        if self.scenario not in SCENARIOS:
            raise ValueError(f"scenario {self.scenario!r} unknown; known: {list(SCENARIOS)}")
        if self.small_policy not in ("ignore", "drop"):
            raise ValueError(f"small_policy {self.small_policy!r} must be 'ignore' or 'drop'")
        if not 0.0 <= self.val_fraction <= 1.0:
            raise ValueError(f"val_fraction {self.val_fraction} outside [0, 1]")
        if not 0.0 <= self.car_fraction <= 1.0:
            raise ValueError(f"car_fraction {self.car_fraction} outside [0, 1]")
        if self.density < 0 or self.speed_scale <= 0 or self.fps <= 0:
            raise ValueError("density must be >= 0, speed_scale and fps > 0")
        if not 0.0 <= self.ego_prob <= 1.0:
            raise ValueError(f"ego_prob {self.ego_prob} outside [0, 1]")
        if len(self.ego_speed) != 2 or not 0 < self.ego_speed[0] <= self.ego_speed[1]:
            raise ValueError(f"ego_speed {self.ego_speed} must be (min, max) m/s with 0 < min <= max")
        if not 0.2 <= self.horizon <= 0.8:
            raise ValueError(f"horizon {self.horizon} outside [0.2, 0.8]")

    def val_sequences(self) -> list[int]:
        """Indices of the validation sequences: the last round(val_fraction * n); at least
        one when val_fraction > 0 and n >= 2, and at least one train sequence left unless
        val_fraction is 1 (then all are val)."""
        n = self.sequences
        k = int(round(self.val_fraction * n))
        if self.val_fraction > 0 and n >= 2:
            k = max(k, 1)
        if self.val_fraction < 1:
            k = min(k, n - 1)
        return list(range(n - k, n))

    def scenario_of(self, seq_index: int) -> str:
        if self.scenario == "mixed":
            return "crossing" if seq_index in self.val_sequences() else "default"
        return self.scenario
