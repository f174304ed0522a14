"""Colours, per-object pattern sheets and the static street background.

A pattern sheet is a small BGR image (random palette + stripes/checks/blotches/noise) that
is resized onto an object's body every frame, so its appearance stays the same over time.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

PATTERNS = ("solid", "hstripes", "vstripes", "diag", "checker", "blotch", "gradient", "dots", "twotone")

# Common car paints (BGR) with rough frequencies.
CAR_PAINTS = np.array(
    [[235, 235, 235], [25, 25, 28], [180, 180, 185], [110, 110, 115], [30, 30, 170],
     [140, 70, 20], [70, 30, 15], [40, 90, 40], [20, 180, 220], [20, 110, 230], [40, 60, 90]],
    dtype=np.float32,
)
CAR_PAINT_P = np.array([0.2, 0.18, 0.16, 0.12, 0.09, 0.07, 0.05, 0.04, 0.03, 0.03, 0.03])
SKIN = np.array([[185, 205, 240], [150, 175, 225], [105, 140, 195], [70, 100, 150], [45, 65, 100]],
                dtype=np.float32)
HAIR = np.array([[20, 20, 25], [30, 45, 70], [50, 90, 140], [120, 160, 200], [150, 150, 150]],
                dtype=np.float32)


def hsv_bgr(h: float, s: float, v: float) -> np.ndarray:
    """One HSV colour (h in [0, 360), s, v in [0, 1]) -> BGR float32 in 0..255."""
    px = np.array([[[h / 2.0, s * 255.0, v * 255.0]]], dtype=np.float32).clip(0, [179.9, 255, 255])
    return cv2.cvtColor(px.astype(np.uint8), cv2.COLOR_HSV2BGR)[0, 0].astype(np.float32)


def random_palette(rng, kind: str, avoid_hue: float | None = None) -> tuple[np.ndarray, float]:
    """(3, 3) BGR palette (main, second, accent) and its main hue.

    avoid_hue: pick a main hue at least 120 degrees away (for look-alike pairs that must
    differ in appearance) and a saturated, clearly different colour.
    """
    if avoid_hue is not None:
        # saturated main colour far from avoid_hue, second colour of a nearby hue, so the
        # object's overall colour is unmistakably its own
        hue = (avoid_hue + rng.uniform(120, 240)) % 360
        sat, val = rng.uniform(0.6, 0.95), rng.uniform(0.6, 0.95)
        main = hsv_bgr(hue, sat, val)
        second = hsv_bgr((hue + rng.uniform(-25, 25)) % 360, sat, val * rng.uniform(0.55, 0.8))
        accent = hsv_bgr(rng.uniform(0, 360), rng.uniform(0.5, 1.0), rng.uniform(0.5, 1.0))
        return np.stack([main, second, accent]).clip(0, 255), float(hue)
    elif kind == "car" and rng.random() < 0.8:
        main = CAR_PAINTS[rng.choice(len(CAR_PAINTS), p=CAR_PAINT_P)] + rng.normal(0, 8, 3)
        hue = float(cv2.cvtColor(main.clip(0, 255).astype(np.uint8)[None, None], cv2.COLOR_BGR2HSV)[0, 0, 0]) * 2
    else:
        hue = rng.uniform(0, 360)
        main = hsv_bgr(hue, rng.uniform(0.2, 0.9), rng.uniform(0.25, 0.9))
    second = hsv_bgr((hue + rng.uniform(60, 300)) % 360, rng.uniform(0.1, 0.9), rng.uniform(0.15, 0.95))
    accent = hsv_bgr(rng.uniform(0, 360), rng.uniform(0.5, 1.0), rng.uniform(0.5, 1.0))
    return np.stack([main, second, accent]).clip(0, 255), float(hue)


def smooth_noise(rng, h: int, w: int, cells: int = 6) -> np.ndarray:
    """Low-frequency noise in [0, 1], (h, w) float32 (random grid, bicubic upsampling)."""
    gh, gw = max(2, cells * h // max(h, w) + 2), max(2, cells * w // max(h, w) + 2)
    g = rng.random((gh, gw)).astype(np.float32)
    out = cv2.resize(g, (w, h), interpolation=cv2.INTER_CUBIC)
    return out.clip(0, 1)


def pattern_sheet(rng, h: int, w: int, palette: np.ndarray, pattern: str | None = None,
                  plain_prob: float = 0.0) -> tuple[np.ndarray, str]:
    """A (h, w, 3) uint8 texture drawn from `palette` with one of PATTERNS, plus fine noise."""
    if pattern is None:
        pattern = "solid" if rng.random() < plain_prob else str(rng.choice(PATTERNS))
    main, second, accent = palette
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    period = rng.uniform(0.12, 0.35) * max(h, w)
    if pattern == "solid":
        sel = np.zeros((h, w), np.float32)
    elif pattern == "hstripes":
        sel = ((yy / (period * h / max(h, w)) + rng.random()) % 1.0 < 0.5).astype(np.float32)
    elif pattern == "vstripes":
        sel = ((xx / (period * w / max(h, w)) + rng.random()) % 1.0 < 0.45).astype(np.float32)
    elif pattern == "diag":
        sel = (((xx + yy) / period + rng.random()) % 1.0 < 0.4).astype(np.float32)
    elif pattern == "checker":
        p = period * 0.6
        sel = (((xx // p) + (yy // p)) % 2).astype(np.float32)
    elif pattern == "blotch":
        sel = (smooth_noise(rng, h, w, 5) > 0.55).astype(np.float32)
    elif pattern == "gradient":
        sel = (yy / max(h - 1, 1)).astype(np.float32)
    elif pattern == "dots":
        p = period * 0.5
        sel = ((((xx % p) - p / 2) ** 2 + ((yy % p) - p / 2) ** 2) < (p / 4) ** 2).astype(np.float32)
    elif pattern == "twotone":
        sel = (yy > h * rng.uniform(0.35, 0.65)).astype(np.float32)
    else:
        raise ValueError(f"unknown pattern {pattern!r}")
    col = main[None, None] * (1 - sel[..., None]) + second[None, None] * sel[..., None]
    if rng.random() < 0.3:  # an accent band (logo, stripe)
        y0 = int(rng.uniform(0.2, 0.7) * h)
        col[y0:y0 + max(1, h // 10)] = accent
    shade = 0.85 + 0.3 * smooth_noise(rng, h, w, 4)[..., None]
    col = col * shade + rng.normal(0, 6, (h, w, 3))
    return col.clip(0, 255).astype(np.uint8), pattern


# ---- background -------------------------------------------------------------------------


def load_background(folder, rng, width: int, height: int) -> np.ndarray:
    """One real frame from `folder`, scaled to cover (width, height) and centre-cropped."""
    folder = Path(folder)
    files = sorted(p for p in folder.glob("*") if p.suffix.lower() in (".png", ".jpg", ".jpeg"))
    if not folder.is_dir():
        raise FileNotFoundError(f"{folder}: backgrounds folder not found")
    if not files:
        raise ValueError(f"{folder}: no .png/.jpg images for backgrounds")
    p = files[int(rng.integers(len(files)))]
    img = cv2.imread(str(p), cv2.IMREAD_COLOR)
    if img is None:
        raise ValueError(f"{p}: cannot read background image")
    s = max(width / img.shape[1], height / img.shape[0])
    img = cv2.resize(img, (max(width, round(img.shape[1] * s)), max(height, round(img.shape[0] * s))),
                     interpolation=cv2.INTER_AREA)
    y0 = (img.shape[0] - height) // 2
    x0 = (img.shape[1] - width) // 2
    return np.ascontiguousarray(img[y0:y0 + height, x0:x0 + width])


def street_background(rng, cam, road) -> np.ndarray:
    """The static street: sky, far skyline and facades, road with lane marks, kerbs,
    sidewalks and a verge, all projected through `cam` (a scene.Camera) per pixel."""
    W, H = cam.width, cam.height
    f, cx, yh = cam.f, cam.cx, cam.horizon_y
    img = np.zeros((H, W, 3), np.float32)
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float32)
    # sky
    top = hsv_bgr(rng.uniform(195, 225), rng.uniform(0.2, 0.6), rng.uniform(0.7, 0.95))
    low = hsv_bgr(rng.uniform(190, 230), rng.uniform(0.0, 0.2), rng.uniform(0.8, 1.0))
    a = (yy / max(yh, 1)).clip(0, 1)[..., None]
    img[:] = top * (1 - a) + low * a
    clouds = smooth_noise(rng, H, W, 9)
    img += (clouds[..., None] > 0.6) * (clouds[..., None] - 0.6) * 200
    # buildings on both sides (planes |X| = road.facade_x) and a far skyline
    dx = np.abs(xx - cx) + 1e-3
    zf = np.minimum(f * road.facade_x / dx, road.skyline_z)
    seg_len = rng.uniform(8, 25, 64)
    edges = np.cumsum(seg_len)
    heights = rng.uniform(5, 28, 64)
    gaps = rng.random(64) < 0.12
    hues = rng.uniform(0, 360, 64)
    hues = np.where(rng.random(64) < 0.6, rng.uniform(15, 45, 64), hues)  # mostly brick/stone/beige
    sats = rng.uniform(0.03, 0.25, 64)
    vals = rng.uniform(0.3, 0.8, 64)
    side = np.where(xx > cx, 1, 0)
    skey = np.where(zf >= road.skyline_z - 1e-3, (xx / (W / 12.0)).astype(np.int64) + 30 * side, 0)
    seg = np.searchsorted(edges, zf).clip(0, 63)
    seg = np.where(skey > 0, (skey % 64), (seg + 17 * side) % 64)
    hb = heights[seg]
    ytop = yh + f * (cam.cam_h - hb) / zf
    ybot = yh + f * cam.cam_h / zf
    bmask = (yy >= ytop) & (yy <= ybot) & ~gaps[seg]
    facade = np.zeros((64, 3), np.float32)
    for i in range(64):
        facade[i] = hsv_bgr(hues[i], sats[i], vals[i])
    bcol = facade[seg]
    # windows: a grid in (along-street distance, height above ground)
    yup = cam.cam_h - (yy - yh) * zf / f
    win = ((yup % 3.2) > 1.0) & ((yup % 3.2) < 2.3) & ((zf % 2.8) < 1.6) & (yup > 1.2)
    wcol = np.array([80, 70, 60], np.float32) + 60 * smooth_noise(rng, H, W, 20)[..., None]
    bcol = np.where(win[..., None], wcol, bcol)
    bcol = bcol * (0.9 + 0.2 * smooth_noise(rng, H, W, 30)[..., None])
    img = np.where(bmask[..., None], bcol, img)
    # ground: everything below the horizon, depth from the row
    g = yy > yh + 0.5
    Z = np.where(g, f * cam.cam_h / np.maximum(yy - yh, 0.5), 1e6)
    X = (xx - cx) * Z / f
    gcol = ground_colour(rng, X, Z, road)
    # distance haze
    haze = (1.0 - np.exp(-Z / 120.0)).clip(0, 0.6)[..., None]
    gcol = gcol * (1 - haze) + low * haze
    img = np.where(g[..., None] & ~bmask[..., None], gcol, img)
    # far trees on the verges (background clutter beyond the sidewalks)
    for _ in range(int(rng.integers(3, 9))):
        z = rng.uniform(35, 110)
        xw = rng.choice([-1, 1]) * rng.uniform(road.right_edge + road.sidewalk + 1.5, road.facade_x - 2)
        _far_tree(img, rng, cam, xw, z)
    return img.clip(0, 255).astype(np.uint8)


def ground_colour(rng, X, Z, road, patch_cells: int = 40) -> np.ndarray:
    """Colours (float32 BGR) of ground points (X, Z) in metres: asphalt with patches, lane
    marks, kerbs, tiled sidewalks, verge, zebra crossing and cross street at
    road.crossing_z. Noise is drawn at the resolution of the X grid."""
    asphalt = hsv_bgr(rng.uniform(0, 360), rng.uniform(0, 0.08), rng.uniform(0.3, 0.45))
    pave = hsv_bgr(rng.uniform(0, 60), rng.uniform(0.05, 0.2), rng.uniform(0.55, 0.75))
    verge_green = rng.random() < 0.6
    verge = hsv_bgr(rng.uniform(70, 120), rng.uniform(0.3, 0.6), rng.uniform(0.25, 0.5)) if verge_green \
        else hsv_bgr(rng.uniform(20, 50), rng.uniform(0.1, 0.3), rng.uniform(0.4, 0.6))
    n_fine = rng.normal(0, 1, X.shape).astype(np.float32)
    n_low = smooth_noise(rng, *X.shape, 25)
    gcol = np.empty(X.shape + (3,), np.float32)
    road_m = (X > road.left_edge) & (X < road.right_edge)
    side_m = ((X <= road.left_edge) & (X > road.left_edge - road.sidewalk)) | \
             ((X >= road.right_edge) & (X < road.right_edge + road.sidewalk))
    gcol[:] = verge * (0.8 + 0.4 * n_low[..., None]) + 8 * n_fine[..., None]
    pave_tex = pave * (0.9 + 0.2 * n_low[..., None]) + 5 * n_fine[..., None]
    tiles = ((np.abs(X) % 1.2) < 0.05) | ((Z % 1.2) < 0.05)
    pave_tex = np.where((tiles & (Z < 30))[..., None], pave_tex * 0.8, pave_tex)
    gcol = np.where(side_m[..., None], pave_tex, gcol)
    road_tex = asphalt * (0.85 + 0.3 * n_low[..., None]) + 6 * n_fine[..., None]
    patches = smooth_noise(rng, *X.shape, patch_cells) > 0.75
    road_tex = np.where(patches[..., None], road_tex * 0.93, road_tex)
    gcol = np.where(road_m[..., None], road_tex, gcol)
    # kerbs
    kerb = (np.abs(X - road.left_edge) < 0.15) | (np.abs(X - road.right_edge) < 0.15)
    gcol = np.where(kerb[..., None], pave * 1.15, gcol)
    # lane marks: dashed separators, a solid centre line and edge lines
    white = np.array([225, 228, 230], np.float32)
    yellow = np.array([60, 200, 230], np.float32)
    lw = 0.07
    dash_phase = rng.uniform(0, 9)
    dash = ((Z + dash_phase) % 9.0) < 3.0
    marks = np.zeros(X.shape, bool)
    for xl in road.dashed:
        marks |= (np.abs(X - xl) < lw) & dash
    for xl in (road.left_edge + 0.3, road.right_edge - 0.3):
        marks |= np.abs(X - xl) < lw
    centre = np.abs(np.abs(X - road.centre) - 0.12) < lw
    gcol = np.where(marks[..., None], white * (0.85 + 0.15 * n_low[..., None]), gcol)
    gcol = np.where((centre & road_m)[..., None], yellow, gcol)
    # zebra crossing at the intersection
    if road.crossing_z is not None:
        zc = road.crossing_z
        zeb = (Z > zc - 4.0) & (Z < zc - 1.0) & road_m & ((X % 1.0) < 0.5)
        gcol = np.where(zeb[..., None], white * 0.95, gcol)
        # the cross street (plain asphalt across the verge/sidewalk)
        cross = (Z > zc - 1.0) & (Z < zc + 6.0) & ~road_m
        gcol = np.where(cross[..., None], road_tex, gcol)
    return gcol


def _far_tree(img, rng, cam, xw, z):
    x = cam.cx + cam.f * xw / z
    yb = cam.horizon_y + cam.f * cam.cam_h / z
    s = cam.f / z
    h_trunk, r = rng.uniform(1.5, 3) * s, rng.uniform(1.5, 3) * s
    if r < 1 or x < -3 * r or x > cam.width + 3 * r:
        return
    trunk = np.array([60, 75, 95], np.float64)
    cv2.rectangle(img, (int(x - 0.15 * s), int(yb - h_trunk)), (int(x + 0.15 * s), int(yb)), trunk.tolist(), -1)
    green = hsv_bgr(rng.uniform(80, 140), rng.uniform(0.4, 0.8), rng.uniform(0.2, 0.5)).astype(np.float64)
    for _ in range(4):
        c = (int(x + rng.normal(0, 0.3) * r), int(yb - h_trunk - r * rng.uniform(0.6, 1.2)))
        cv2.ellipse(img, c, (max(1, int(r * rng.uniform(0.6, 1.0))), max(1, int(r * rng.uniform(0.5, 0.9)))),
                    0, 0, 360, (green * rng.uniform(0.8, 1.2)).tolist(), -1)


# ---- moving camera (ego motion): ground texture maps warped per frame --------------------

GROUND_RES = 0.08  # metres per texel of the finest ground map
GROUND_LEN = 108.0  # Z period of the ground maps (a multiple of the 9 m dash period)
GROUND_HALF = 48.0  # X range +-48 m (a multiple of the 1.2 m tile period)


def ground_maps(rng, road) -> list[tuple[float, np.ndarray]]:
    """Top-down ground texture (rows = Z from 0, columns = X from -GROUND_HALF), periodic
    in both directions, as a mip pyramid [(metres per texel, BGR uint8 map), ...]."""
    nz, nx = int(round(GROUND_LEN / GROUND_RES)), int(round(2 * GROUND_HALF / GROUND_RES))
    zz, xx = np.mgrid[0:nz, 0:nx].astype(np.float32)
    Z = (zz + 0.5) * GROUND_RES
    X = (xx + 0.5) * GROUND_RES - GROUND_HALF
    base = ground_colour(rng, X, Z, road, patch_cells=60).clip(0, 255).astype(np.uint8)
    out = [(GROUND_RES, base)]
    for k in (4, 16):
        small = cv2.resize(base, (nx // k, nz // k), interpolation=cv2.INTER_AREA)
        out.append((GROUND_RES * k, small))
    return out


def sky_layer(rng, cam) -> tuple[np.ndarray, np.ndarray]:
    """Sky gradient with clouds and a distant skyline (static under forward motion), and
    the haze colour of the horizon."""
    W, H = cam.width, cam.height
    yh = cam.horizon_y
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float32)
    top = hsv_bgr(rng.uniform(195, 225), rng.uniform(0.2, 0.6), rng.uniform(0.7, 0.95))
    low = hsv_bgr(rng.uniform(190, 230), rng.uniform(0.0, 0.2), rng.uniform(0.8, 1.0))
    a = (yy / max(yh, 1)).clip(0, 1)[..., None]
    img = top * (1 - a) + low * a
    clouds = smooth_noise(rng, H, W, 9)
    img += (clouds[..., None] > 0.6) * (clouds[..., None] - 0.6) * 200
    z = 250.0
    x = 0.0
    while x < W:
        bw = rng.uniform(0.02, 0.08) * W
        if rng.random() < 0.75:
            hb = rng.uniform(3, 20) * cam.f / z
            col = hsv_bgr(rng.uniform(15, 45) if rng.random() < 0.6 else rng.uniform(0, 360),
                          rng.uniform(0.03, 0.2), rng.uniform(0.35, 0.65))
            col = col * 0.45 + low * 0.55
            cv2.rectangle(img, (int(x), int(yh - hb)), (int(x + bw), int(yh + 2)), col.tolist(), -1)
        x += bw
    return img.clip(0, 255).astype(np.uint8), low


def ground_view(maps, cam, d: float, rows: tuple[int, int], levels: np.ndarray) -> np.ndarray:
    """The ground seen by a camera `d` metres further along the road, for image rows
    [rows[0], rows[1]) below the horizon (levels: mip level per row)."""
    W = cam.width
    G = np.array([[cam.cam_h, 0, -cam.cx * cam.cam_h],
                  [0, 0, cam.f * cam.cam_h],
                  [0, 1, -cam.horizon_y]], np.float64)  # image (x, y, 1) -> ground (X, Z, 1)
    out = np.empty((rows[1] - rows[0], W, 3), np.uint8)
    y = rows[0]
    while y < rows[1]:
        k = levels[y - rows[0]]
        y1 = y
        while y1 < rows[1] and levels[y1 - rows[0]] == k:
            y1 += 1
        res, tex = maps[k]
        A = np.array([[1 / res, 0, GROUND_HALF / res - 0.5],
                      [0, 1 / res, (d % GROUND_LEN) / res - 0.5],
                      [0, 0, 1]], np.float64)
        Tm = np.array([[1, 0, 0], [0, 1, y], [0, 0, 1]], np.float64)
        M = A @ G @ Tm
        out[y - rows[0]:y1 - rows[0]] = cv2.warpPerspective(
            tex, M, (W, y1 - y), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_WRAP)
        y = y1
    return out
