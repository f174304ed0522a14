"""Silhouettes drawn as part-label sprites with cv2 (sub-pixel fixed point, no per-pixel
Python): cars (side / rear / front views, several body types, wheels, cabin, glass,
lights), pedestrians (head, hair, torso, arms and legs with a walking cycle, optional coat
and backpack) and static occluders (pole, tree, truck, pillar, wall/hedge).

Every drawing function paints small integer part labels onto a uint8 canvas; `colourise`
turns labels into colours (label BODY takes the object's pattern sheet), so the mask of a
sprite is simply `labels > 0`.
"""

from __future__ import annotations

import cv2
import numpy as np

BODY, GLASS, TYRE, RIM, HEADLIGHT, SKIN, HAIR, LEGS, SHOES, BAG, TAIL, PLATE, DARK, TRIM = range(1, 15)
N_LABELS = 16
SHIFT = 4
_S = float(1 << SHIFT)


def _pts(p):
    return [np.round(np.asarray(p, np.float64) * _S).astype(np.int32).reshape(-1, 1, 2)]


def poly(c, p, v):
    cv2.fillPoly(c, _pts(p), int(v), cv2.LINE_8, SHIFT)


def ellipse(c, centre, axes, v, angle=0.0):
    ax = (max(1, int(round(axes[0] * _S))), max(1, int(round(axes[1] * _S))))
    cen = (int(round(centre[0] * _S)), int(round(centre[1] * _S)))
    cv2.ellipse(c, cen, ax, float(angle), 0, 360, int(v), -1, cv2.LINE_8, SHIFT)


def limb(c, p0, p1, width, v):
    """A segment of the given width with round ends (arm, leg, pole)."""
    p0 = np.asarray(p0, np.float64)
    p1 = np.asarray(p1, np.float64)
    d = p1 - p0
    n = np.hypot(*d)
    r = max(width / 2.0, 0.5)
    if n > 1e-6:
        nrm = np.array([-d[1], d[0]]) / n * r
        poly(c, [p0 + nrm, p1 + nrm, p1 - nrm, p0 - nrm], v)
    ellipse(c, p0, (r, r), v)
    ellipse(c, p1, (r, r), v)


# ---- cars -------------------------------------------------------------------------------

CAR_TYPES = {
    # belt line, hood height, cabin (rear-bottom, rear-top, front-top, front-bottom) along the
    # length, wheel radius (fraction of height)
    "sedan": dict(belt=0.45, hood=0.5, cab=(0.2, 0.32, 0.6, 0.74), wheel=0.2),
    "hatch": dict(belt=0.47, hood=0.52, cab=(0.05, 0.1, 0.56, 0.72), wheel=0.2),
    "suv": dict(belt=0.5, hood=0.52, cab=(0.04, 0.06, 0.62, 0.74), wheel=0.22),
    "van": dict(belt=0.52, hood=0.6, cab=(0.02, 0.03, 0.74, 0.86), wheel=0.18),
    "compact": dict(belt=0.5, hood=0.55, cab=(0.1, 0.18, 0.6, 0.76), wheel=0.21),
}
CAR_DIMS = {  # length, width, height in metres (ranges)
    "sedan": ((4.3, 4.9), (1.75, 1.85), (1.4, 1.5)),
    "hatch": ((3.9, 4.4), (1.7, 1.8), (1.45, 1.55)),
    "suv": ((4.4, 4.9), (1.85, 1.95), (1.65, 1.8)),
    "van": ((4.8, 5.4), (1.9, 2.0), (1.9, 2.2)),
    "compact": ((3.5, 3.9), (1.6, 1.7), (1.45, 1.55)),
}


def car_params(rng) -> dict:
    kind = str(rng.choice(list(CAR_TYPES), p=[0.4, 0.2, 0.2, 0.1, 0.1]))
    p = {k: v for k, v in CAR_TYPES[kind].items()}
    j = lambda s: rng.uniform(-s, s)  # noqa: E731
    p["belt"] += j(0.03)
    p["hood"] = max(p["belt"], p["hood"] + j(0.03))
    p["cab"] = tuple(np.clip(np.array(p["cab"]) + rng.uniform(-0.025, 0.025, 4), 0.01, 0.95))
    p["wheel"] += j(0.015)
    p["wheels_u"] = (0.17 + j(0.02), 0.81 + j(0.02))
    p["type"] = kind
    dims = CAR_DIMS[kind]
    p["length"], p["width"], p["height"] = (rng.uniform(*r) for r in dims)
    return p


def draw_car_side(c, p, ox, oy, w, h):
    """Side view facing +x, filling the box (ox, oy, w, h)."""
    P = lambda u, v: (ox + u * w, oy + v * h)  # noqa: E731
    belt, hood = p["belt"], p["hood"]
    rb, rt, ft, fb = p["cab"]
    wr = p["wheel"]
    bottom = 1.0 - 0.7 * wr
    poly(c, [P(rb, belt + 0.02), P(rt - 0.03, 0.06), P(rt, 0.0), P(ft - 0.04, 0.0), P(ft, 0.04),
             P(fb, belt + 0.02)], BODY)
    poly(c, [P(0.0, belt + 0.06), P(0.02, belt), P(fb, belt), P(0.96, hood), P(1.0, hood + 0.07),
             P(1.0, bottom - 0.07), P(0.985, bottom), P(0.015, bottom), P(0.0, bottom - 0.07)], BODY)
    mid = 0.5 * (rt + ft)
    poly(c, [P(rb + 0.035, belt - 0.005), P(rt + 0.015, 0.07), P(mid - 0.012, 0.07), P(mid - 0.012, belt - 0.005)], GLASS)
    poly(c, [P(mid + 0.012, belt - 0.005), P(mid + 0.012, 0.07), P(ft - 0.035, 0.07), P(fb - 0.04, belt - 0.005)], GLASS)
    poly(c, [P(0.955, hood + 0.04), P(1.0, hood + 0.08), P(1.0, hood + 0.15), P(0.96, hood + 0.13)], HEADLIGHT)
    poly(c, [P(0.0, belt + 0.07), P(0.025, belt + 0.05), P(0.025, belt + 0.15), P(0.0, belt + 0.16)], TAIL)
    poly(c, [P(0.0, bottom - 0.12), P(1.0, bottom - 0.12), P(1.0, bottom - 0.05), P(0.0, bottom - 0.05)], TRIM)
    r = wr * h
    for u in p["wheels_u"]:
        cx, cy = ox + u * w, oy + h - r
        ellipse(c, (cx, cy - 0.05 * r), (1.18 * r, 1.12 * r), DARK)
        ellipse(c, (cx, cy), (r, r), TYRE)
        ellipse(c, (cx, cy), (0.55 * r, 0.55 * r), RIM)
    # fill the arches below the body line back to the ground only where tyres are: done.


def draw_car_end(c, p, ox, oy, w, h, front: bool):
    """Rear (front=False) or front view filling (ox, oy, w, h)."""
    P = lambda u, v: (ox + u * w, oy + v * h)  # noqa: E731
    belt = p["belt"]
    poly(c, [P(0.08, belt + 0.02), P(0.16, 0.03), P(0.2, 0.0), P(0.8, 0.0), P(0.84, 0.03), P(0.92, belt + 0.02)], BODY)
    poly(c, [P(0.0, belt + 0.08), P(0.04, belt), P(0.96, belt), P(1.0, belt + 0.08), P(1.0, 0.84),
             P(0.97, 0.88), P(0.03, 0.88), P(0.0, 0.84)], BODY)
    poly(c, [P(0.13, belt - 0.01), P(0.2, 0.07), P(0.8, 0.07), P(0.87, belt - 0.01)], GLASS)
    for u0, u1 in ((0.05, 0.2), (0.8, 0.95)):
        poly(c, [P(u0, 0.8), P(u1, 0.8), P(u1, 1.0), P(u0, 1.0)], TYRE)
    lamp = HEADLIGHT if front else TAIL
    poly(c, [P(0.03, belt + 0.05), P(0.2, belt + 0.05), P(0.19, belt + 0.15), P(0.04, belt + 0.15)], lamp)
    poly(c, [P(0.8, belt + 0.05), P(0.97, belt + 0.05), P(0.96, belt + 0.15), P(0.81, belt + 0.15)], lamp)
    if front:
        poly(c, [P(0.28, belt + 0.06), P(0.72, belt + 0.06), P(0.7, belt + 0.2), P(0.3, belt + 0.2)], DARK)
    poly(c, [P(0.0, 0.72), P(1.0, 0.72), P(1.0, 0.8), P(0.0, 0.8)], TRIM)
    poly(c, [P(0.41, 0.62), P(0.59, 0.62), P(0.59, 0.7), P(0.41, 0.7)], PLATE)


# ---- pedestrians ------------------------------------------------------------------------


def ped_params(rng) -> dict:
    return dict(
        height=float(rng.uniform(1.5, 1.95)),
        build=float(rng.uniform(0.85, 1.2)),
        coat=bool(rng.random() < 0.3),
        bag=bool(rng.random() < 0.3),
        stride=float(rng.uniform(0.32, 0.5)),
        hair_long=bool(rng.random() < 0.35),
    )


def draw_ped_side(c, p, ox, oy, w, h, phase: float, walking: bool):
    """Side view facing +x; the figure is h tall, centred in a box of width w."""
    cx = ox + w / 2.0
    b = p["build"]
    A = p["stride"] if walking else 0.04
    s1, s2 = np.sin(phase), np.sin(phase + np.pi)
    bob = 0.01 * h * abs(np.cos(phase)) if walking else 0.0
    top = oy + bob
    hip = np.array([cx, top + 0.52 * h])
    sh = np.array([cx + 0.01 * h, top + 0.19 * h])
    thigh, shin = 0.245 * h, 0.245 * h
    legw, armw = 0.075 * h * b, 0.05 * h * b

    def leg(sn, ph):
        a = A * sn
        bend = max(0.0, np.sin(ph + 0.6)) * A * 1.3
        knee = hip + thigh * np.array([np.sin(a), np.cos(a)])
        foot = knee + shin * np.array([np.sin(a - bend), np.cos(a - bend)])
        foot[1] = min(foot[1], oy + h - 0.02 * h)
        limb(c, hip, knee, legw, LEGS)
        limb(c, knee, foot, legw * 0.85, LEGS)
        poly(c, [foot + (-0.03 * h, -0.02 * h), foot + (0.07 * h, -0.01 * h), foot + (0.07 * h, 0.02 * h),
                 foot + (-0.03 * h, 0.02 * h)], SHOES)

    def arm(sn):
        a = -0.8 * A * sn
        elbow = sh + 0.17 * h * np.array([np.sin(a), np.cos(a)])
        hand = elbow + 0.16 * h * np.array([np.sin(a + 0.35), np.cos(a + 0.35)])
        limb(c, sh, elbow, armw, BODY)
        limb(c, elbow, hand, armw * 0.85, BODY)
        ellipse(c, hand, (armw * 0.55, armw * 0.6), SKIN)

    arm(s2)
    leg(s2, phase + np.pi)
    tw = 0.075 * h * b
    poly(c, [(sh[0] - tw, sh[1] - 0.02 * h), (sh[0] + tw, sh[1] - 0.02 * h), (hip[0] + tw * 0.9, hip[1] + 0.02 * h),
             (hip[0] - tw * 0.9, hip[1] + 0.02 * h)], BODY)
    if p["coat"]:
        poly(c, [(hip[0] - tw, hip[1] - 0.05 * h), (hip[0] + tw, hip[1] - 0.05 * h),
                 (hip[0] + tw * 1.5, top + 0.74 * h), (hip[0] - tw * 1.5, top + 0.74 * h)], BODY)
    if p["bag"]:
        poly(c, [(sh[0] - tw * 2.0, sh[1] + 0.01 * h), (sh[0] - tw * 0.8, sh[1]), (sh[0] - tw * 0.8, sh[1] + 0.25 * h),
                 (sh[0] - tw * 1.9, sh[1] + 0.24 * h)], BAG)
    leg(s1, phase)
    limb(c, (cx + 0.01 * h, top + 0.12 * h), (cx + 0.012 * h, top + 0.17 * h), 0.045 * h, SKIN)
    ellipse(c, (cx - 0.008 * h, top + 0.068 * h), (0.056 * h, 0.062 * h), HAIR)
    ellipse(c, (cx + 0.012 * h, top + 0.08 * h), (0.048 * h, 0.058 * h), SKIN)
    if p["hair_long"]:
        poly(c, [(cx - 0.06 * h, top + 0.06 * h), (cx - 0.01 * h, top + 0.07 * h), (cx - 0.02 * h, top + 0.17 * h),
                 (cx - 0.065 * h, top + 0.16 * h)], HAIR)
    arm(s1)


def draw_ped_end(c, p, ox, oy, w, h, phase: float, walking: bool, front: bool):
    """Front (front=True) or back view, centred in the box (ox, oy, w, h)."""
    cx = ox + w / 2.0
    b = p["build"]
    top = oy + (0.008 * h * abs(np.cos(phase)) if walking else 0.0)
    legw, armw = 0.075 * h * b, 0.05 * h * b
    hip_y = top + 0.52 * h
    for side, ph in ((-1, phase), (1, phase + np.pi)):
        lift = 0.04 * h * max(0.0, np.sin(ph)) if walking else 0.0
        hx = cx + side * 0.045 * h * b
        foot = (hx + side * 0.005 * h, oy + h - 0.03 * h - lift)
        limb(c, (hx, hip_y), foot, legw, LEGS)
        poly(c, [(foot[0] - legw * 0.6, foot[1]), (foot[0] + legw * 0.6, foot[1]),
                 (foot[0] + legw * 0.6, foot[1] + 0.03 * h), (foot[0] - legw * 0.6, foot[1] + 0.03 * h)], SHOES)
    shy = top + 0.19 * h
    tw = 0.11 * h * b
    poly(c, [(cx - tw, shy - 0.02 * h), (cx + tw, shy - 0.02 * h), (cx + 0.8 * tw, hip_y + 0.02 * h),
             (cx - 0.8 * tw, hip_y + 0.02 * h)], BODY)
    if p["coat"]:
        poly(c, [(cx - 0.85 * tw, hip_y - 0.05 * h), (cx + 0.85 * tw, hip_y - 0.05 * h),
                 (cx + 1.1 * tw, top + 0.74 * h), (cx - 1.1 * tw, top + 0.74 * h)], BODY)
    for side, ph in ((-1, phase + np.pi), (1, phase)):
        sw = 0.02 * h * np.sin(ph) if walking else 0.0
        s0 = (cx + side * (tw + armw * 0.3), shy)
        hand = (cx + side * (tw + armw * 0.6), shy + 0.32 * h - abs(sw))
        limb(c, s0, hand, armw, BODY)
        ellipse(c, hand, (armw * 0.55, armw * 0.6), SKIN)
    if p["bag"] and not front:
        poly(c, [(cx - 0.7 * tw, shy + 0.02 * h), (cx + 0.7 * tw, shy + 0.02 * h), (cx + 0.65 * tw, shy + 0.26 * h),
                 (cx - 0.65 * tw, shy + 0.26 * h)], BAG)
    limb(c, (cx, top + 0.12 * h), (cx, top + 0.17 * h), 0.045 * h, SKIN)
    if front:
        ellipse(c, (cx, top + 0.066 * h), (0.054 * h, 0.062 * h), HAIR)
        ellipse(c, (cx, top + 0.08 * h), (0.047 * h, 0.056 * h), SKIN)
    else:
        ellipse(c, (cx, top + 0.075 * h), (0.052 * h, 0.064 * h), HAIR)
    if p["hair_long"]:
        poly(c, [(cx - 0.055 * h, top + 0.07 * h), (cx + 0.055 * h, top + 0.07 * h), (cx + 0.05 * h, top + 0.17 * h),
                 (cx - 0.05 * h, top + 0.17 * h)], HAIR if not front else HAIR)
        if front:
            ellipse(c, (cx, top + 0.085 * h), (0.04 * h, 0.05 * h), SKIN)


# ---- static occluders -------------------------------------------------------------------

OCCLUDER_DIMS = {  # width, height in metres (ranges); "large" ones hide whole objects
    "truck": ((2.5, 2.6), (3.0, 3.8)),
    "truck_side": ((6.5, 9.5), (3.0, 3.8)),
    "pillar": ((1.2, 1.6), (2.8, 3.4)),
    "wall": ((3.0, 6.0), (2.2, 2.8)),
    "tree": ((2.5, 4.0), (4.5, 7.0)),  # crown width
    "pole": ((0.18, 0.3), (5.0, 8.0)),
}
LARGE_OCCLUDERS = ("truck", "truck_side", "pillar", "wall")
# The fully opaque rectangle of each large occluder in box units (u0, u1, v_top, v_bottom):
# what an object must stay inside (in the image) to be completely hidden.
OCCLUDER_SOLID = {
    "truck": (0.04, 0.96, 0.0, 0.95),
    "truck_side": (0.0, 0.76, 0.0, 0.95),
    "pillar": (0.04, 0.96, 0.1, 0.97),
    "wall": (0.0, 1.0, 0.05, 1.0),
}


def draw_occluder(c, kind: str, ox, oy, w, h, rng):
    P = lambda u, v: (ox + u * w, oy + v * h)  # noqa: E731
    if kind == "truck":
        poly(c, [P(0, 0), P(1, 0), P(1, 0.82), P(0, 0.82)], BODY)
        for u0, u1 in ((0.04, 0.24), (0.76, 0.96)):
            poly(c, [P(u0, 0.86), P(u1, 0.86), P(u1, 1.0), P(u0, 1.0)], TYRE)
        poly(c, [P(0.0, 0.82), P(1.0, 0.82), P(1.0, 0.88), P(0.0, 0.88)], TRIM)
        poly(c, [P(0.2, 0.88), P(0.8, 0.88), P(0.8, 0.96), P(0.2, 0.96)], DARK)  # underrun bar
        poly(c, [P(0.03, 0.7), P(0.15, 0.7), P(0.15, 0.76), P(0.03, 0.76)], TAIL)
        poly(c, [P(0.85, 0.7), P(0.97, 0.7), P(0.97, 0.76), P(0.85, 0.76)], TAIL)
        poly(c, [P(0.495, 0.02), P(0.505, 0.02), P(0.505, 0.8), P(0.495, 0.8)], DARK)
    elif kind == "truck_side":
        poly(c, [P(0, 0), P(0.76, 0), P(0.76, 0.8), P(0, 0.8)], BODY)
        poly(c, [P(0.78, 0.25), P(0.93, 0.25), P(1.0, 0.45), P(1.0, 0.85), P(0.78, 0.85)], TRIM)
        poly(c, [P(0.8, 0.29), P(0.92, 0.29), P(0.97, 0.45), P(0.8, 0.45)], GLASS)
        poly(c, [P(0.0, 0.8), P(1.0, 0.8), P(1.0, 0.86), P(0.0, 0.86)], DARK)
        poly(c, [P(0.0, 0.8), P(0.76, 0.8), P(0.76, 0.96), P(0.0, 0.96)], DARK)  # side guard
        r = 0.1 * h
        for u in (0.12, 0.22, 0.62, 0.88):
            ellipse(c, (ox + u * w, oy + h - r), (r, r), TYRE)
            ellipse(c, (ox + u * w, oy + h - r), (0.5 * r, 0.5 * r), RIM)
    elif kind == "pillar":
        ellipse(c, P(0.5, 0.05), (0.55 * w, 0.05 * h), DARK)
        poly(c, [P(0.04, 0.05), P(0.96, 0.05), P(0.96, 0.97), P(0.04, 0.97)], BODY)
        poly(c, [P(0.0, 0.95), P(1.0, 0.95), P(1.0, 1.0), P(0.0, 1.0)], DARK)
    elif kind == "wall":
        poly(c, [P(0, 0.03), P(0.02, 0), P(0.98, 0), P(1, 0.03), P(1, 1), P(0, 1)], BODY)
        poly(c, [P(0, 0), P(1, 0), P(1, 0.05), P(0, 0.05)], TRIM)
    elif kind == "tree":
        poly(c, [P(0.45, 0.35), P(0.55, 0.35), P(0.58, 1.0), P(0.42, 1.0)], TRIM)
        rc = h * 0.28
        for _ in range(6):
            ellipse(c, (ox + w / 2 + rng.normal(0, 0.35) * rc, oy + rc * rng.uniform(0.7, 1.4)),
                    (rc * rng.uniform(0.5, 0.8), rc * rng.uniform(0.45, 0.7)), BODY)
    elif kind == "pole":
        poly(c, [P(0.0, 0.05), P(1.0, 0.05), P(1.0, 1.0), P(0.0, 1.0)], TRIM)
        arm = 6.0 * w
        poly(c, [(ox, oy + 0.05 * h), (ox + w, oy + 0.05 * h), (ox + w - arm, oy), (ox - arm, oy)], TRIM)
        ellipse(c, (ox - arm, oy + 0.01 * h), (1.2 * w, 0.01 * h + 1), HEADLIGHT)
    else:
        raise ValueError(f"unknown occluder {kind!r}")


# ---- colouring --------------------------------------------------------------------------


def colourise(labels: np.ndarray, lut: np.ndarray, sheet: np.ndarray | None,
              legs_sheet: np.ndarray | None = None) -> np.ndarray:
    """Labels (h, w) -> BGR float32 (h, w, 3): lut per label, BODY (and LEGS) from sheets."""
    col = lut[labels]
    h, w = labels.shape
    if sheet is not None:
        m = labels == BODY
        if m.any():
            col[m] = cv2.resize(sheet, (w, h), interpolation=cv2.INTER_LINEAR)[m]
    if legs_sheet is not None:
        m = labels == LEGS
        if m.any():
            col[m] = cv2.resize(legs_sheet, (w, h), interpolation=cv2.INTER_LINEAR)[m]
    return col
