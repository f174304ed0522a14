"""Scene planning and rendering of one synthetic sequence.

World: a street seen from a car standing in its lane (KITTI rig: camera 1.65 m above the
road). X is lateral (metres, + right), Z depth (metres ahead); everything stands on the
ground plane, so an object at depth Z has its foot row at horizon + f*1.65/Z and is f/Z
pixels per metre tall: perspective comes from the geometry. Traffic streams (oncoming
cars, cars ahead, parked cars, cross traffic, pedestrians crossing, walking along and
standing on the sidewalks) are planned for the whole sequence up front, plus scripted
events: objects that pass fully behind a static occluder and come back, objects that
cross each other, and (scenario "crossing") look-alike pairs that pass or bounce.

With a moving camera (SynthConfig.ego_prob) positions are planned on the ground and
shifted by the distance driven; the road is a ground texture warped per frame.

Rendering paints far to near (background, shadows, then actors and occluders sorted by
depth); the instance map is the z-buffer, so masks are disjoint by construction.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from motskit.data.classes import CAR, IGNORE, PEDESTRIAN
from motskit.data.containers import Detections
from motskit.data.kitti_mots import IGNORE_ID
from motskit.data.synth import shapes as sh
from motskit.data.synth import textures as tx
from motskit.data.synth.config import SynthConfig

Z_MIN = 2.5  # nearer than this an actor is not drawn (it has left the view)
SIDE_R, SIDE_L, REAR, FRONT = 0, 1, 2, 3


@dataclass
class Camera:
    width: int
    height: int
    f: float
    cx: float
    horizon_y: float
    cam_h: float = 1.65

    @classmethod
    def for_config(cls, cfg: SynthConfig) -> "Camera":
        f = min(0.58 * cfg.width, 1.95 * cfg.height)
        return cls(cfg.width, cfg.height, f, cfg.width / 2.0, cfg.horizon * cfg.height)

    def foot(self, X, Z):
        """Image (x, y) of ground point (X, Z)."""
        return self.cx + self.f * X / Z, self.horizon_y + self.f * self.cam_h / Z

    def x_to_world(self, x, Z):
        return (x - self.cx) * Z / self.f

    def half_width_m(self, Z):
        """Half the visible width (metres) at depth Z."""
        return self.cx * Z / self.f


@dataclass
class Road:
    left_edge: float = -8.75
    right_edge: float = 5.25
    sidewalk: float = 3.0
    dashed: tuple = (-5.25, 1.75)
    centre: float = -1.75
    facade_x: float = 25.0
    skyline_z: float = 220.0
    crossing_z: float | None = None


@dataclass
class Actor:
    """One annotated object: class, shape, appearance and its planned path (NaN = absent)."""

    cls: int
    params: dict
    X: np.ndarray
    Z: np.ndarray
    view: np.ndarray
    walking: bool
    lut: np.ndarray
    sheet: np.ndarray
    legs_sheet: np.ndarray | None
    gain: np.ndarray
    tag: str
    phase: np.ndarray = field(default=None)
    hue: float = 0.0
    pattern: str = ""


@dataclass
class Occluder:
    kind: str
    X: float
    Z: float
    w: float
    h: float
    colour: np.ndarray = None  # pre-rendered sprite (static camera)
    mask: np.ndarray = None
    x0: int = 0
    y0: int = 0
    lut: np.ndarray = None
    sheet: np.ndarray = None
    seed: int = 0  # moving camera: the shape is redrawn every frame from this seed


def occluder_canvas(cam: Camera, occ: Occluder, Z: float, rng):
    """Label canvas of `occ` seen at depth Z, and its top-left image position."""
    s = cam.f / Z
    w, h = occ.w * s, occ.h * s
    x, yb = cam.foot(occ.X, Z)
    pad = int(np.ceil(6.5 * w)) + 2 if occ.kind == "pole" else 2
    x0, y0 = int(np.floor(x - w / 2)) - pad, int(np.floor(yb - h)) - 2
    canvas = np.zeros((int(np.ceil(h)) + 4, int(np.ceil(w)) + 2 * pad + 1), np.uint8)
    sh.draw_occluder(canvas, occ.kind, x - w / 2 - x0, yb - h - y0, w, h, rng)
    return canvas, x0, y0


def occluder_colour(occ: Occluder, canvas):
    col = sh.colourise(canvas, occ.lut, occ.sheet)
    rows = np.linspace(1.05, 0.85, canvas.shape[0], dtype=np.float32)[:, None, None]
    return (col * rows).clip(0, 255).astype(np.uint8), canvas > 0


# ---- appearance -------------------------------------------------------------------------


def _appearance(rng, cls: int, avoid_hue: float | None = None, avoid_pattern: str | None = None):
    kind = "car" if cls == CAR else "ped"
    pal, hue = tx.random_palette(rng, kind, avoid_hue)
    lut = np.zeros((sh.N_LABELS, 3), np.float32)
    lut[sh.GLASS] = tx.hsv_bgr(rng.uniform(190, 230), rng.uniform(0.1, 0.4), rng.uniform(0.12, 0.35))
    lut[sh.TYRE] = (22, 22, 24)
    lut[sh.RIM] = np.full(3, rng.uniform(90, 190))
    lut[sh.HEADLIGHT] = (200, 230, 240)
    lut[sh.TAIL] = (30, 30, 190)
    lut[sh.PLATE] = (215, 215, 210) if rng.random() < 0.7 else (60, 200, 230)
    lut[sh.DARK] = (30, 30, 32)
    lut[sh.TRIM] = pal[0] * 0.6 if rng.random() < 0.5 else np.array((35, 35, 38))
    lut[sh.SKIN] = tx.SKIN[rng.integers(len(tx.SKIN))] + rng.normal(0, 6, 3)
    lut[sh.HAIR] = tx.HAIR[rng.integers(len(tx.HAIR))] + rng.normal(0, 5, 3)
    lut[sh.SHOES] = tx.hsv_bgr(rng.uniform(0, 360), rng.uniform(0, 0.5), rng.uniform(0.1, 0.6))
    lut[sh.BAG] = pal[2] * 0.8
    lut[sh.BODY] = pal[0]
    pattern = None
    if avoid_pattern is not None:
        choices = [p for p in tx.PATTERNS if p != avoid_pattern and p != "solid"]
        pattern = str(rng.choice(choices))
    if cls == CAR:
        sheet, pattern = tx.pattern_sheet(rng, 24, 64, pal, pattern, plain_prob=0.55)
        legs = None
    else:
        sheet, pattern = tx.pattern_sheet(rng, 32, 20, pal, pattern)
        legs_pal = np.stack([tx.hsv_bgr(rng.uniform(0, 360), rng.uniform(0, 0.6), rng.uniform(0.1, 0.6)),
                             pal[1], pal[2]])
        # trousers/skirts: patterns that vary with height only, so legs swinging across the
        # sheet keep their colours
        legs_pattern = "solid" if rng.random() < 0.7 else str(rng.choice(["hstripes", "gradient", "twotone"]))
        legs, _ = tx.pattern_sheet(rng, 32, 12, legs_pal, legs_pattern)
        lut[sh.LEGS] = legs_pal[0]
    return lut.clip(0, 255), sheet, legs, hue, pattern


def _gain(rng, T, amp):
    t = np.arange(T)
    per = rng.uniform(25, 80)
    return (1.0 + amp * np.sin(2 * np.pi * t / per + rng.uniform(0, 2 * np.pi))
            + 0.3 * amp * np.sin(2 * np.pi * t / (per * 0.37) + rng.uniform(0, 2 * np.pi))).astype(np.float32)


# ---- planning ---------------------------------------------------------------------------


class Planner:
    """Plans all actors and occluders of one sequence from its own generator."""

    def __init__(self, cfg: SynthConfig, rng: np.random.Generator, scenario: str):
        self.cfg = cfg
        self.rng = rng
        self.scenario = scenario
        self.cam = Camera.for_config(cfg)
        self.T = cfg.frames
        self.fps = cfg.fps
        zc = float(rng.uniform(16, 32)) if rng.random() < 0.7 else None
        self.road = Road(crossing_z=zc)
        self.actors: list[Actor] = []
        self.occluders: list[Occluder] = []
        self.events: list[dict] = []
        self.car_frac = float(np.clip(rng.beta(4 * cfg.car_fraction + 0.5, 4 * (1 - cfg.car_fraction) + 0.5), 0, 1)) \
            if 0 < cfg.car_fraction < 1 else cfg.car_fraction
        self.min_h = cfg.min_height_frac * cfg.height
        # stream weights: the car/pedestrian mix of this sequence relative to the default 0.6
        self.car_w = self.car_frac / 0.6
        self.ped_w = (1.0 - self.car_frac) / 0.4
        self.min_occ_z = 0.0
        # moving camera: forward speed (m/s) and distance driven by each frame
        self.ego = 0.0
        if cfg.ego_prob > 0 and rng.random() < cfg.ego_prob:
            self.ego = float(rng.uniform(*cfg.ego_speed)) * cfg.speed_scale
        self.d = self.ego * np.arange(self.T, dtype=np.float64) / self.fps

    def _dz(self, t):
        """Distance the camera has driven at (fractional, possibly negative) frame t."""
        return self.ego * t / self.fps

    # -- actor construction
    def _new_actor(self, cls, X, Z, tag, params=None, appearance=None, walking=True, view=None):
        rng = self.rng
        if params is None:
            params = sh.car_params(rng) if cls == CAR else sh.ped_params(rng)
        lut, sheet, legs, hue, pattern = appearance or _appearance(rng, cls)
        X = np.asarray(X, np.float64)
        Z = np.asarray(Z, np.float64)
        if view is None:
            vx = np.gradient(np.nan_to_num(X)) if self.T > 1 else np.zeros(self.T)
            vz = np.gradient(np.nan_to_num(Z)) if self.T > 1 else np.zeros(self.T)
            lateral = np.abs(vx) >= np.abs(vz)
            view = np.where(lateral, np.where(vx >= 0, SIDE_R, SIDE_L), np.where(vz > 0, REAR, FRONT))
            still = (np.abs(vx) < 1e-6) & (np.abs(vz) < 1e-6)
            view = np.where(still, REAR if rng.random() < 0.5 else FRONT, view)
        view = np.asarray(view, np.int8)
        step = np.hypot(np.gradient(np.nan_to_num(X)), np.gradient(np.nan_to_num(Z))) if self.T > 1 else np.zeros(self.T)
        stride_m = 0.75 * params.get("height", 1.7)
        phase = rng.uniform(0, 2 * np.pi) + np.cumsum(step) / stride_m * np.pi
        if self.ego and tag != "ahead":
            Z = Z - self.d  # world (ground) positions -> camera-relative depth
        a = Actor(cls, params, X, Z, view, walking, lut, sheet, legs,
                  _gain(rng, self.T, self.cfg.lighting_jitter), tag, phase, hue, pattern)
        if self._visible_somewhere(a):
            self.actors.append(a)
            return a
        return None

    def _dims(self, a: Actor, view):
        """(box width m, height m) for a view."""
        p = a.params
        if a.cls == CAR:
            return (p["length"] if view in (SIDE_R, SIDE_L) else p["width"]), p["height"]
        return (0.5 if view in (SIDE_R, SIDE_L) else 0.36) * p["height"], p["height"]

    def _visible_somewhere(self, a: Actor) -> bool:
        ok = np.isfinite(a.X) & np.isfinite(a.Z) & (a.Z > Z_MIN)
        if not ok.any():
            return False
        t = np.nonzero(ok)[0]
        Z, X = a.Z[t], a.X[t]
        wm = np.array([self._dims(a, v)[0] for v in a.view[t]])
        x, _ = self.cam.foot(X, Z)
        half = 0.5 * wm * self.cam.f / Z
        return bool(np.any((x + half > 0) & (x - half < self.cam.width)))

    def _speed(self, cls, lo_hi_car=(6, 13), lo_hi_ped=(0.8, 1.9)):
        lo, hi = lo_hi_car if cls == CAR else lo_hi_ped
        return float(self.rng.uniform(lo, hi)) * self.cfg.speed_scale

    def _cls(self):
        return CAR if self.rng.random() < self.car_frac else PEDESTRIAN

    def _arrivals(self, rate, t_lo, min_gap=0.0):
        """Poisson arrival frames in [t_lo, T), at least `min_gap` frames apart."""
        rate = rate * self.cfg.density
        span = self.T - t_lo
        n = self.rng.poisson(max(rate * span, 0.0))
        ts = np.sort(self.rng.uniform(t_lo, self.T, n))
        out = []
        for t in ts:
            if not out or t - out[-1] >= min_gap:
                out.append(t)
        return np.asarray(out)

    def _lin(self, t0, X0, Z0, vx, vz, wobble=0.0, lim=None):
        """Positions over frames 0..T-1 of a mover at (X0, Z0) at frame t0 with velocity
        (m/s); a smooth speed modulation `wobble`; absent outside `lim(X, Z)` and before t0."""
        t = np.arange(self.T, dtype=np.float64)
        tau = (t - t0) / self.fps
        if wobble:
            per = self.rng.uniform(3, 8)
            ph = self.rng.uniform(0, 2 * np.pi)
            tau = tau + wobble * per / (2 * np.pi) * (np.sin(2 * np.pi * tau / per + ph) - np.sin(ph))
        X = X0 + vx * tau
        Z = Z0 + vz * tau
        ok = t >= t0
        if lim is not None:
            ok &= lim(X, Z - self.ego * t / self.fps)  # limits apply to camera-relative depth
        return np.where(ok, X, np.nan), np.where(ok, Z, np.nan)

    def plan(self):
        rng, cam, road, T = self.rng, self.cam, self.road, self.T
        fps = self.fps
        # oncoming cars (lanes -7, -3.5): from 95 m to the camera, one speed per lane
        for lane in (-7.0, -3.5):
            v = self._speed(CAR, (8, 15))
            for t0 in self._arrivals(0.045 * self.car_w, -95.0 / (v + self.ego) * fps, min_gap=15):
                X, Z = self._lin(t0, lane + rng.normal(0, 0.2), 95.0 + self._dz(t0), 0.0, -v, 0.05,
                                 lambda X, Z: Z > Z_MIN)
                self._new_actor(CAR, X, Z, "oncoming", walking=False)
        # a car ahead in the ego lane, its distance slowly changing
        if rng.random() < 0.7 * min(1.0, self.cfg.density):
            vrel = rng.uniform(-1.5, 2.5) * self.cfg.speed_scale
            X, Z = self._lin(0.0, rng.normal(0, 0.15), rng.uniform(8, 30), 0.0, vrel, 0.3,
                             lambda X, Z: (Z > 6) & (Z < 100))
            self._new_actor(CAR, X, Z, "ahead", walking=False)
        # parked cars (right parking strip) and standing pedestrians
        D = float(self.d[-1])  # metres driven during the sequence (0: static camera)
        n_park = rng.poisson(6.0 * self.cfg.density * self.car_w * (74.0 + D) / 74.0)
        for z in np.sort(rng.uniform(6, 80 + D, n_park)):
            X = np.full(T, 4.35 + rng.normal(0, 0.1))
            self._new_actor(CAR, X, np.full(T, z), "parked", walking=False,
                            view=np.full(T, REAR if rng.random() < 0.8 else FRONT))
        for _ in range(rng.poisson(0.7 * self.cfg.density * self.ped_w)):
            side = rng.choice([-1, 1])
            xw = rng.uniform(road.right_edge + 0.5, road.right_edge + road.sidewalk - 0.3) if side > 0 \
                else rng.uniform(road.left_edge - road.sidewalk + 0.3, road.left_edge - 0.5)
            z = rng.uniform(6, 45 + D)
            X = xw + 0.05 * np.sin(np.arange(T) / rng.uniform(5, 15))
            self._new_actor(PEDESTRIAN, X, np.full(T, z), "standing", walking=False,
                            view=np.full(T, int(rng.choice([SIDE_R, SIDE_L, REAR, FRONT]))))
        # cross traffic at the intersection
        if road.crossing_z is not None:
            for lane_dz, sgn in ((-1.75, 1), (1.75, -1)):
                v = self._speed(CAR, (5, 12))
                for t0 in self._arrivals(0.02 * self.car_w, -90, min_gap=20):
                    z = road.crossing_z + lane_dz + 2.5
                    xs = -sgn * (cam.half_width_m(z) + 6)
                    X, Z = self._lin(t0, xs, z, sgn * v, 0.0, 0.1, lambda X, Z: np.abs(X) < cam.half_width_m(Z) + 8)
                    self._new_actor(CAR, X, Z, "cross_traffic", walking=False)
        # pedestrians crossing the view laterally
        for t0 in self._arrivals(0.005 * self.ped_w, -250):
            z = rng.uniform(6, 30)
            sgn = rng.choice([-1, 1])
            v = self._speed(PEDESTRIAN)
            xs = -sgn * (cam.half_width_m(z) + 1)
            if self.ego:  # z is the depth half way across
                z += self._dz(t0 + (cam.half_width_m(z) + 1) / v * fps)
            X, Z = self._lin(t0, xs, z, sgn * v, rng.normal(0, 0.1), 0.15,
                             lambda X, Z: (np.abs(X) < cam.half_width_m(np.maximum(Z, 1)) + 2) & (Z > Z_MIN))
            self._new_actor(PEDESTRIAN, X, Z, "ped_crossing")
            self._companions(X, Z, lateral=True)
        # pedestrians walking along the sidewalks
        for side in (-1, 1):
            for t0 in self._arrivals(0.0035 * self.ped_w, -300):
                xw = rng.uniform(road.right_edge + 0.4, road.right_edge + road.sidewalk - 0.4) if side > 0 \
                    else rng.uniform(road.left_edge - road.sidewalk + 0.4, road.left_edge - 0.4)
                away = rng.random() < 0.5
                v = self._speed(PEDESTRIAN)
                z0 = (Z_MIN + 0.5 if away else 60.0) if not self.ego else 60.0 + self._dz(t0)
                X, Z = self._lin(t0, xw, z0, 0.0, v if away else -v, 0.15,
                                 lambda X, Z: (Z > Z_MIN) & (Z < 62))
                self._new_actor(PEDESTRIAN, X, Z, "ped_sidewalk")
                self._companions(X, Z, lateral=False)
        if self.scenario == "crossing":
            for i in range(self.cfg.crossing_pairs):
                self._plan_crossing(lookalike=True, slot=(i, self.cfg.crossing_pairs))
            # occluders stand behind the look-alike pairs, never hiding them
            zs = [self.actors[k].Z for e in self.events for k in e["actors"]]
            self.min_occ_z = max((float(np.nanmax(z)) for z in zs), default=0.0) + 2.0
        if self.ego:
            self._plan_ego_occluders()
        else:
            self._plan_occluders()
        for _ in range(self.cfg.crossings):
            self._plan_crossing(lookalike=False)
        if len(self.actors) > 60000:
            raise ValueError(f"too many objects planned ({len(self.actors)}); lower density or frames")
        return self

    def _companions(self, X, Z, lateral: bool):
        """Pedestrians walking in a group: 0-2 companions sharing the leader's path at a
        small offset (they overlap and occlude each other, as groups in KITTI do)."""
        rng = self.rng
        n = int(rng.choice([0, 1, 2], p=[0.7, 0.22, 0.08]))
        for _ in range(n):
            if lateral:
                dx, dz = rng.uniform(-0.6, 0.6), rng.choice([-1, 1]) * rng.uniform(0.4, 1.0)
            else:
                dx, dz = rng.choice([-1, 1]) * rng.uniform(0.45, 0.8), rng.uniform(-0.8, 0.8)
            Zc = Z + dz
            self._new_actor(PEDESTRIAN, X + dx, np.where(Zc > Z_MIN, Zc, np.nan), "ped_group")

    # -- scripted events
    def _plan_occluders(self):
        """Static occluders, non-overlapping in the image. Large ones (truck, pillar, wall)
        are at most 30% of the image wide and get a scripted passer behind them."""
        rng, cam = self.rng, self.cam
        spans = []
        for i in range(self.cfg.max_occluders):
            if rng.random() >= self.cfg.occluder_prob:
                continue
            large = i == 0 or rng.random() < 0.4
            for _ in range(10):
                u = rng.uniform(0.3, 0.7) if large else rng.uniform(0.1, 0.9)
                z = rng.uniform(8, 20)
                if large:
                    kind = str(rng.choice(["pillar", "wall", "truck_side", "truck"]))
                    if kind in ("pillar", "wall"):
                        # on a sidewalk: pick its lateral position, then the depth that puts
                        # it at image position u (within the middle 40% of the image)
                        side = 1 if rng.random() < 0.6 else -1
                        road = self.road
                        Xs = rng.uniform(road.right_edge + 0.6, road.right_edge + road.sidewalk - 0.6) if side > 0 \
                            else rng.uniform(road.left_edge - road.sidewalk + 0.6, road.left_edge - 0.6)
                        z = max(rng.uniform(12, 30), abs(Xs) * cam.f / (0.2 * cam.width))
                        u = 0.5 + Xs * cam.f / (z * cam.width)
                else:
                    kind = str(rng.choice(["tree", "pole"]))
                (w0, w1), (h0, h1) = sh.OCCLUDER_DIMS[kind]
                w_m = float(rng.uniform(w0, w1))
                z = max(z, self.min_occ_z)
                if large:
                    z = max(z, w_m * cam.f / (0.3 * cam.width))
                X = cam.x_to_world(u * cam.width, z)
                half = 0.5 * w_m * cam.f / z + 0.08 * cam.width
                span = (u * cam.width - half, u * cam.width + half)
                if all(span[1] < a or span[0] > b for a, b in spans):
                    break
            else:
                continue
            spans.append(span)
            occ = Occluder(kind, float(X), float(z), w_m, float(rng.uniform(h0, h1)))
            self._render_occluder(occ)
            self.occluders.append(occ)
            if kind in sh.LARGE_OCCLUDERS:
                self._plan_pass_behind(occ)

    def _render_occluder(self, occ: Occluder):
        """Static camera: draw the occluder once (shape first, then its look)."""
        canvas, x0, y0 = occluder_canvas(self.cam, occ, occ.Z, self.rng)
        self._occluder_look(occ)
        occ.colour, occ.mask = occluder_colour(occ, canvas)
        occ.x0, occ.y0 = x0, y0

    def _occluder_look(self, occ: Occluder):
        rng = self.rng
        lut = np.zeros((sh.N_LABELS, 3), np.float32)
        if occ.kind == "tree":
            pal = np.stack([tx.hsv_bgr(rng.uniform(80, 140), rng.uniform(0.4, 0.8), rng.uniform(0.25, 0.5)),
                            tx.hsv_bgr(rng.uniform(70, 130), rng.uniform(0.4, 0.8), rng.uniform(0.15, 0.35)),
                            tx.hsv_bgr(100, 0.5, 0.6)])
            sheet, _ = tx.pattern_sheet(rng, 48, 48, pal, "blotch")
            lut[sh.TRIM] = (50, 70, 95)
        elif occ.kind == "pole":
            sheet = None
            lut[sh.TRIM] = np.full(3, rng.uniform(70, 140))
        else:
            pal, _ = tx.random_palette(rng, "other")
            if occ.kind == "wall" and rng.random() < 0.5:
                pal = np.stack([tx.hsv_bgr(rng.uniform(80, 140), 0.6, 0.35), tx.hsv_bgr(110, 0.6, 0.22), pal[2]])
                pattern = "blotch"
            else:
                pattern = None
            sheet, _ = tx.pattern_sheet(rng, 64, 64, pal, pattern)
            lut[sh.TRIM] = pal[1] * 0.7
        lut[sh.GLASS] = (60, 50, 40)
        lut[sh.TYRE] = (22, 22, 24)
        lut[sh.RIM] = (120, 120, 120)
        lut[sh.TAIL] = (30, 30, 180)
        lut[sh.DARK] = (30, 30, 32)
        lut[sh.HEADLIGHT] = (200, 230, 240)
        occ.lut, occ.sheet = lut, sheet

    def _plan_ego_occluders(self):
        """Moving camera: roadside occluders fixed to the ground, met along the way (they
        approach and leave the view; no scripted passes)."""
        rng, cam = self.rng, self.cam
        D = float(self.d[-1])
        n = int(rng.binomial(self.cfg.max_occluders + int(D // 40), self.cfg.occluder_prob))
        for _ in range(n):
            kind = str(rng.choice(["tree", "pole", "truck", "truck_side", "pillar", "wall"]))
            road = self.road
            if kind in ("truck", "truck_side"):
                X = road.right_edge - 1.0 - rng.uniform(0, 0.5)
            else:
                side = 1 if rng.random() < 0.6 else -1
                X = rng.uniform(road.right_edge + 0.4, road.right_edge + road.sidewalk - 0.4) if side > 0 \
                    else rng.uniform(road.left_edge - road.sidewalk + 0.4, road.left_edge - 0.4)
            z_w = rng.uniform(8, 40 + D)
            (w0, w1), (h0, h1) = sh.OCCLUDER_DIMS[kind]
            occ = Occluder(kind, float(X), float(z_w), float(rng.uniform(w0, w1)), float(rng.uniform(h0, h1)))
            if kind == "truck_side":
                occ.kind = kind = "truck"  # parked along the road: seen from behind
                occ.w = float(rng.uniform(*sh.OCCLUDER_DIMS["truck"][0]))
            occ.seed = int(rng.integers(2**31))
            self._occluder_look(occ)
            self.occluders.append(occ)

    def _plan_pass_behind(self, occ: Occluder):
        """An actor walking/driving laterally behind `occ`: visible, fully hidden for a few
        frames, visible again (scripted so that it happens inside the sequence)."""
        rng, cam, T = self.rng, self.cam, self.T
        for _ in range(40):
            cls = self._cls()
            params = sh.car_params(rng) if cls == CAR else sh.ped_params(rng)
            h_obj = params["height"]
            w_obj = params["length"] if cls == CAR else 0.5 * h_obj
            z = occ.Z + rng.uniform(2.0, 1.5 * occ.Z)
            s_obj = cam.f / z
            if h_obj * s_obj < 1.4 * self.min_h:
                continue
            # the occluder's solid rectangle in the image, and the object's extent at its depth
            u0, u1, v0, v1 = sh.OCCLUDER_SOLID[occ.kind]
            so = cam.f / occ.Z
            ox, yb_o = cam.foot(occ.X, occ.Z)
            left = ox - occ.w * so / 2
            oc_x = left + 0.5 * (u0 + u1) * occ.w * so
            occ_w = (u1 - u0) * occ.w * so
            top_occ = yb_o - (1 - v0) * occ.h * so
            bot_occ = yb_o - (1 - v1) * occ.h * so
            wo = w_obj * s_obj + 2.0
            _, yb_obj = cam.foot(0.0, z)
            top_obj = yb_obj - h_obj * s_obj
            if top_occ > top_obj - 1 or bot_occ < yb_obj + 1 or occ_w - wo < 2:
                continue
            if oc_x - occ_w / 2 - wo < 0 or oc_x + occ_w / 2 + wo > cam.width:
                continue  # it could not be seen fully on both sides
            t_c = rng.uniform(0.4, 0.6) * (T - 1)
            M = min(t_c, T - 1 - t_c) - 2
            if M < 2:
                return
            s_lo = (occ_w + wo) / 2.0 / M
            s_hi = (occ_w - wo) / 3.0
            if s_lo > s_hi:
                continue
            v_nat = self._speed(cls, (4, 10)) * cam.f / z / self.fps  # px/frame
            s = float(np.clip(v_nat, s_lo, s_hi))
            sgn = rng.choice([-1, 1])
            v = sgn * s * z * self.fps / cam.f  # m/s
            Xc = cam.x_to_world(oc_x, z)
            lim = cam.half_width_m(z) + w_obj
            X = Xc + v * (np.arange(T) - t_c) / self.fps
            X = np.where(np.abs(X) < lim, X, np.nan)
            a = self._new_actor(cls, X, np.where(np.isfinite(X), z, np.nan), "behind_occluder", params=params)
            if a is not None:
                hidden = (occ_w - wo) / 2.0 / s
                self.events.append(dict(type="occlusion", actor=len(self.actors) - 1, occluder=occ.kind,
                                        frame=round(float(t_c), 2),
                                        hidden_frames=[int(np.ceil(t_c - hidden)), int(np.floor(t_c + hidden))]))
            return

    def _plan_crossing(self, lookalike: bool, slot=(0, 1)):
        """Two actors crossing each other. Look-alike pairs: same class and shape, nearly the
        same depth and speed, clearly different colours/patterns; they pass or bounce."""
        rng, cam, T = self.rng, self.cam, self.T
        i, n = slot
        t_c = ((i + 1) / (n + 1) + rng.uniform(-0.08, 0.08)) * (T - 1) if lookalike else rng.uniform(0.3, 0.7) * (T - 1)
        x_m = rng.uniform(0.25, 0.75) * cam.width
        cls = self._cls()
        if lookalike:
            z1 = rng.uniform(8, 22) if cls == PEDESTRIAN else rng.uniform(12, 28)
            z2 = z1 + rng.uniform(0.4, 1.2)
            kind = "bounce" if rng.random() < 0.5 else "pass"
            p1 = sh.car_params(rng) if cls == CAR else sh.ped_params(rng)
            p2 = {k: (v * rng.uniform(0.98, 1.02) if isinstance(v, float) and k in ("length", "width", "height", "build")
                      else v) for k, v in p1.items()}
            cls2 = cls
            v1 = self._speed(cls, (4, 9))
            v2 = v1 * rng.uniform(0.95, 1.05)
        else:
            z1 = rng.uniform(7, 18)
            z2 = z1 + rng.uniform(2, 10)
            kind = "pass"
            cls2 = self._cls()
            p1 = p2 = None
            v1, v2 = self._speed(cls, (4, 10)), self._speed(cls2, (4, 10))
        sgn = rng.choice([-1, 1])
        t = np.arange(T, dtype=np.float64)
        out = []
        app1 = _appearance(rng, cls, avoid_hue=float(rng.uniform(0, 360))) if lookalike else None
        for k, (c, z, v, p, d) in enumerate(((cls, z1, v1, p1, sgn), (cls2, z2, v2, p2, -sgn))):
            Xm = cam.x_to_world(x_m, z)
            if kind == "bounce":
                tau = 2.5
                vel = d * v * np.tanh((t_c - t) / tau)  # approach, meet, turn back
                X = Xm + np.cumsum(vel) / self.fps
                X = X - np.interp(t_c, t, X) + Xm - d * 0.15 * (1 if k == 0 else -1)
            else:
                X = Xm + d * v * (t - t_c) / self.fps
            lim = cam.half_width_m(z) + 6
            X = np.where(np.abs(X) < lim, X, np.nan)
            app = None
            if lookalike:
                app = app1 if k == 0 else _appearance(rng, c, avoid_hue=app1[3], avoid_pattern=app1[4])
            view = None
            if kind == "bounce":
                view = np.full(T, SIDE_R if d > 0 else SIDE_L, np.int8)
                view[t > t_c] = SIDE_L if d > 0 else SIDE_R
            a = self._new_actor(c, X, np.where(np.isfinite(X), z + self._dz(t_c), np.nan),
                                "lookalike" if lookalike else "crossing",
                                params=p, appearance=app, view=view)
            out.append(len(self.actors) - 1 if a is not None else None)
        if None not in out:
            self.events.append(dict(type="crossing", kind=kind, lookalike=lookalike, actors=out,
                                    frame=round(float(t_c), 2)))


# ---- rendering --------------------------------------------------------------------------


class Renderer:
    """Draws planned frames: image (BGR uint8), internal z-buffer (uint16 actor index+1)
    and the projected full height of each actor."""

    def __init__(self, plan: Planner, background: np.ndarray):
        self.p = plan
        self.cam = plan.cam
        self.bg = background
        cfg = plan.cfg
        rng = plan.rng
        H, W = cfg.height, cfg.width
        self.noise = None
        if cfg.noise_sigma > 0:  # as (positive, negative) uint8 parts for saturating cv2.add/subtract
            self.noise = []
            for _ in range(2):
                nz = np.rint(rng.normal(0, cfg.noise_sigma, (H + 16, W + 16, 3))).clip(-255, 255)
                self.noise.append((np.maximum(nz, 0).astype(np.uint8), np.maximum(-nz, 0).astype(np.uint8)))
        self.noise_pick = rng.integers(0, 16, (cfg.frames, 3))
        self.flicker = (1.0 + rng.normal(0, 0.008, cfg.frames)).astype(np.float32)
        # per-sequence exposure and white balance (overcast / sunny / evening)
        self.colour = (rng.uniform(0.8, 1.12) * (1 + rng.normal(0, 0.04, 3))).astype(np.float32)
        self.blur = cfg.blur_sigma
        self.vignette = None
        if rng.random() < 0.7:
            yy, xx = np.mgrid[0:H, 0:W].astype(np.float32)
            r2 = ((xx - W / 2) / (W / 2)) ** 2 + ((yy - H / 2) / (H / 2)) ** 2 * 0.3
            self.vignette = (1.0 - 0.12 * r2).clip(0.75, 1)[..., None]
        self.ground = None
        if self.bg is None:  # moving camera: sky layer + ground warped per frame
            self.bg, low = tx.sky_layer(rng, self.cam)
            self.maps = tx.ground_maps(rng, plan.road)
            y0 = int(np.floor(self.cam.horizon_y + 0.5)) + 1
            ys = np.arange(y0, H, dtype=np.float64)
            Z = self.cam.f * self.cam.cam_h / np.maximum(ys - self.cam.horizon_y, 0.5)
            dZ = Z ** 2 / (self.cam.f * self.cam.cam_h)  # metres of road per pixel row
            res = np.array([r for r, _ in self.maps])
            levels = np.array([int(np.argmax(4 * res >= dz)) if (4 * res >= dz).any() else len(res) - 1
                               for dz in dZ])
            haze = (1.0 - np.exp(-Z / 120.0)).clip(0, 0.6).astype(np.float32)[:, None, None]
            gain = np.ones((len(ys), W, 1), np.float32) if self.vignette is None else self.vignette[y0:]
            self.ground = (y0, levels, (1 - haze) * gain, (low * haze * gain).astype(np.float32))
        if self.vignette is not None:
            self.bg = (self.bg.astype(np.float32) * self.vignette).clip(0, 255).astype(np.uint8)

    def actor_box(self, a: Actor, t: int):
        """(x_centre, y_foot, box_w_px, h_px) or None when not drawn at t."""
        X, Z = a.X[t], a.Z[t]
        if not (np.isfinite(X) and np.isfinite(Z)) or Z <= Z_MIN:
            return None
        wm, hm = self.p._dims(a, int(a.view[t]))
        s = self.cam.f / Z
        x, y = self.cam.foot(X, Z)
        w, h = wm * s, hm * s
        if x + w / 2 < 0 or x - w / 2 > self.cam.width or y - h > self.cam.height or h < 0.5:
            return None
        return x, y, w, h

    def _car_oblique(self, a: Actor, t: int, box):
        """A car seen from behind/front off the optical axis: its end face plus the side
        that faces the camera, warped in perspective towards the vanishing point."""
        x, y, w, h = box
        p, cam = a.params, self.cam
        X, Z = float(a.X[t]), float(a.Z[t])
        L = p["length"]
        xs = X + p["width"] / 2 if X < 0 else X - p["width"] / 2  # the side plane facing the axis
        xn = cam.cx + cam.f * xs / Z
        xf = cam.cx + cam.f * xs / (Z + L)
        yfb = cam.horizon_y + cam.f * cam.cam_h / (Z + L)
        hf = cam.f * p["height"] / (Z + L)
        xmin, xmax = min(x - w / 2, xf), max(x + w / 2, xf)
        x0, y0 = int(np.floor(xmin)) - 1, int(np.floor(y - h)) - 1
        canvas = np.zeros((int(np.ceil(h)) + 3, int(np.ceil(xmax - xmin)) + 3), np.uint8)
        front = int(a.view[t]) == FRONT
        sh.draw_car_end(canvas, p, x - w / 2 - x0, y - h - y0, w, h, front=front)
        sw = max(4, int(np.ceil(h * L / p["height"])))
        sh_ = max(4, int(np.ceil(h)))
        side = np.zeros((sh_ + 2, sw + 2), np.uint8)
        sh.draw_car_side(side, p, 1, 1, sw, sh_)
        rear_e = [(1, 1), (1, sh_ + 1)]
        front_e = [(sw + 1, 1), (sw + 1, sh_ + 1)]
        near = [(xn - x0, y - h - y0), (xn - x0, y - y0)]
        far = [(xf - x0, yfb - hf - y0), (xf - x0, yfb - y0)]
        src = np.float32(front_e + rear_e) if front else np.float32(rear_e + front_e)
        dst = np.float32(near + far)
        M = cv2.getPerspectiveTransform(src, dst)
        warped = cv2.warpPerspective(side, M, (canvas.shape[1], canvas.shape[0]), flags=cv2.INTER_NEAREST,
                                     borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        side_px = (warped > 0) & (canvas == 0)
        canvas[side_px] = warped[side_px]
        return x0, y0, canvas, side_px

    def sprite(self, a: Actor, t: int, box):
        x, y, w, h = box
        v = int(a.view[t])
        if a.cls == CAR and v in (REAR, FRONT) and abs(a.X[t]) > a.params["width"] / 2 + 0.2:
            x0, y0, canvas, side_px = self._car_oblique(a, t, box)
            col = sh.colourise(canvas, a.lut, a.sheet, a.legs_sheet)
            col[side_px] *= 0.8
            rows = np.linspace(1.12, 0.82, canvas.shape[0], dtype=np.float32)[:, None, None]
            col = (col * (rows * a.gain[t])).clip(0, 255).astype(np.uint8)
            return x0, y0, col, canvas > 0
        x0, y0 = int(np.floor(x - w / 2)) - 1, int(np.floor(y - h)) - 1
        canvas = np.zeros((int(np.ceil(h)) + 3, int(np.ceil(w)) + 3), np.uint8)
        ox, oy = x - w / 2 - x0, y - h - y0
        if a.cls == CAR:
            if v in (SIDE_R, SIDE_L):
                sh.draw_car_side(canvas, a.params, ox, oy, w, h)
            else:
                sh.draw_car_end(canvas, a.params, ox, oy, w, h, front=v == FRONT)
        else:
            if v in (SIDE_R, SIDE_L):
                sh.draw_ped_side(canvas, a.params, ox, oy, w, h, float(a.phase[t]), a.walking)
            else:
                sh.draw_ped_end(canvas, a.params, ox, oy, w, h, float(a.phase[t]), a.walking, front=v == FRONT)
        if v == SIDE_L:
            # mirror about the box centre (the canvas is padded asymmetrically)
            canvas = np.ascontiguousarray(canvas[:, ::-1])
            x0 = int(round(2 * x - (x0 + canvas.shape[1])))
        col = sh.colourise(canvas, a.lut, a.sheet, a.legs_sheet)
        top, bot = (1.12, 0.82) if a.cls == CAR else (1.06, 0.9)
        rows = np.linspace(top, bot, canvas.shape[0], dtype=np.float32)[:, None, None]
        col = (col * (rows * a.gain[t])).clip(0, 255).astype(np.uint8)
        return x0, y0, col, canvas > 0

    def _paste(self, img, idm, x0, y0, col, mask, value):
        H, W = idm.shape
        h, w = mask.shape
        xa, ya = max(x0, 0), max(y0, 0)
        xb, yb = min(x0 + w, W), min(y0 + h, H)
        if xa >= xb or ya >= yb:
            return
        m = mask[ya - y0:yb - y0, xa - x0:xb - x0]
        np.copyto(img[ya:yb, xa:xb], col[ya - y0:yb - y0, xa - x0:xb - x0], where=m[..., None])
        np.copyto(idm[ya:yb, xa:xb], np.uint16(value), where=m)

    def _shadow(self, img, a: Actor, box):
        x, y, w, h = box
        wm_true = w if a.cls == CAR else 0.3 * h
        ax, ay = 0.55 * wm_true, max(1.0, (0.12 if a.cls == CAR else 0.05) * h)
        H, W = img.shape[:2]
        x0, x1 = int(max(0, x - ax - 1)), int(min(W, x + ax + 2))
        y0, y1 = int(max(0, y - ay - 1)), int(min(H, y + ay + 2))
        if x0 >= x1 or y0 >= y1:
            return
        m = np.zeros((y1 - y0, x1 - x0), np.uint8)
        sh.ellipse(m, (x - x0, y - y0 - 0.3 * ay), (ax, ay), 1)
        roi = img[y0:y1, x0:x1]
        roi[m > 0] = (roi[m > 0] * 0.55).astype(np.uint8)

    def frame(self, t: int):
        """-> (image BGR uint8, z-buffer uint16 of actor index + 1, projected heights)."""
        img = self.bg.copy()
        H, W = img.shape[:2]
        if self.ground is not None:
            y0, levels, mul, add = self.ground
            g = tx.ground_view(self.maps, self.cam, float(self.p.d[t]), (y0, H), levels)
            img[y0:] = (g * mul + add).clip(0, 255).astype(np.uint8)
        idm = np.zeros((H, W), np.uint16)
        items = []
        heights = np.zeros(len(self.p.actors) + 1, np.float32)
        for k, a in enumerate(self.p.actors):
            box = self.actor_box(a, t)
            if box is None:
                continue
            heights[k + 1] = box[3]
            items.append((a.Z[t], 0, k, box))
            self._shadow(img, a, box)
        for j, o in enumerate(self.p.occluders):
            z = o.Z - self.p.d[t] if self.p.ego else o.Z
            if z > Z_MIN + 0.5:
                items.append((z, 1, j, None))
        items.sort(key=lambda it: (-it[0], it[1], it[2]))
        for z, is_occ, k, box in items:
            if is_occ:
                o = self.p.occluders[k]
                if self.p.ego:
                    canvas, x0, y0 = occluder_canvas(self.cam, o, z, np.random.default_rng(o.seed))
                    col, m = occluder_colour(o, canvas)
                    self._paste(img, idm, x0, y0, col, m, 0)
                else:
                    self._paste(img, idm, o.x0, o.y0, o.colour, o.mask, 0)
            else:
                x0, y0, col, m = self.sprite(self.p.actors[k], t, box)
                self._paste(img, idm, x0, y0, col, m, k + 1)
        if self.blur > 0:
            img = cv2.GaussianBlur(img, (0, 0), self.blur)
        g = self.colour * float(self.flicker[t])
        img = cv2.transform(img, np.diag(g).astype(np.float32))
        if self.noise is not None:
            i, dy, dx = self.noise_pick[t]
            pos, neg = self.noise[i % 2]
            img = cv2.subtract(cv2.add(img, pos[dy:dy + H, dx:dx + W]), neg[dy:dy + H, dx:dx + W])
        return img, idm, heights


class Annotator:
    """z-buffer -> KITTI MOTS GT: ids class*1000+n in order of first appearance (never
    reused), tiny/far/mostly hidden objects to the ignore region (id 10000, class 10)."""

    def __init__(self, plan: Planner):
        self.p = plan
        cfg = plan.cfg
        self.min_h = cfg.min_height_frac * cfg.height
        self.min_px = max(4, int(round(cfg.min_visible_frac * cfg.width * cfg.height)))
        self.drop_small = cfg.small_policy == "drop"
        self.gt_ids: dict[int, int] = {}  # actor index -> GT id
        self.next_n = {CAR: 1, PEDESTRIAN: 1}
        self.seen: dict[int, list[int]] = {}  # actor index -> frames where it is annotated
        self.t = 0

    def __call__(self, idm: np.ndarray, heights: np.ndarray):
        n = len(self.p.actors)
        counts = np.bincount(idm.reshape(-1), minlength=n + 1)
        lut = np.zeros(n + 1, np.uint16)
        present = np.nonzero(counts[1:])[0] + 1
        for k in present:
            a = self.p.actors[k - 1]
            small = heights[k] < self.min_h or counts[k] < self.min_px
            if small:
                lut[k] = 0 if self.drop_small else IGNORE_ID
                continue
            gid = self.gt_ids.get(k - 1)
            if gid is None:
                if self.next_n[a.cls] > 999:
                    raise ValueError(f"more than 999 {'cars' if a.cls == CAR else 'pedestrians'} in one "
                                     "sequence; lower density or frames")
                gid = a.cls * 1000 + self.next_n[a.cls]
                self.next_n[a.cls] += 1
                self.gt_ids[k - 1] = gid
            lut[k] = gid
            self.seen.setdefault(k - 1, []).append(self.t)
        self.t += 1
        final = np.take(lut, idm)
        vals = np.unique(lut[present])
        vals = vals[vals != 0]
        H, W = idm.shape
        if len(vals) == 0:
            return final, Detections.empty(H, W)
        classes = np.where(vals == IGNORE_ID, IGNORE, vals // 1000)
        return final, Detections(H, W, classes, np.ones(len(vals)), vals, rles=idmap_to_rles(final, vals))


def idmap_to_rles(idmap: np.ndarray, vals) -> list[dict]:
    """RLEs (pycocotools compressed, str counts) of `idmap == v` for each v in vals, from
    the runs of the column-major id map (one pass, no per-object full-frame bitmaps)."""
    from pycocotools import mask as mask_utils

    h, w = idmap.shape
    flat = np.ascontiguousarray(idmap.T).ravel()
    n = flat.size
    change = np.flatnonzero(flat[1:] != flat[:-1]) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change, [n]])
    segval = flat[starts]
    vals = np.asarray(vals)
    keep = np.isin(segval, vals)
    starts, ends, segval = starts[keep], ends[keep], segval[keep]
    order = np.argsort(segval, kind="stable")
    starts, ends, segval = starts[order], ends[order], segval[order]
    lo = np.searchsorted(segval, vals, "left")
    hi = np.searchsorted(segval, vals, "right")
    out = []
    for v, a, b in zip(vals, lo, hi):
        s, e = starts[a:b], ends[a:b]
        counts = np.empty(2 * len(s) + 1, np.int64)
        if len(s) == 0:
            counts = np.array([n])
        else:
            counts[0] = s[0]
            counts[1::2] = e - s
            counts[2:-1:2] = s[1:] - e[:-1]
            counts[-1] = n - e[-1]
            if counts[-1] == 0:
                counts = counts[:-1]
        r = mask_utils.frPyObjects({"counts": counts.tolist(), "size": [h, w]}, h, w)
        r["counts"] = r["counts"].decode("ascii")
        out.append(r)
    return out
