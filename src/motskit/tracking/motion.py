"""Motion of all tracks of a frame at once: centre of mass and log size under constant velocity.

Per track the state is a position p (centre of mass, px), a log size l = log sqrt(area), and
their per-frame rates v, r. This is an alpha-beta filter (the steady-state Kalman filter of
a constant-velocity model) with position gain 1 (masks locate an object to a pixel) and
velocity gain 1 - m, m = `momentum`:

    predict (gap g):   p + v g,   size exp(l + r g)   (size change clipped to [1/2, 2])
    update:            OC-SORT's observation-centric re-update: after a gap of g frames the
                       filter is run over g virtual observations on the straight line from p to
                       the observation z, which in closed form is
                       v <- s + m^g (v - s),  s = (z - p) / g   (same for r with log sizes),
                       p <- z, so a track that reappears is not carried by a stale velocity.
                       A track without a velocity takes s.
    camera motion:     the median prediction error of the tracks matched first (seen in the
                       previous frame) is what the camera changed this frame; it moves the
                       position of every other track of the class (`compensate`).
"""

from __future__ import annotations

import numpy as np

MAX_SCALE_LOG = float(np.log(2.0))


def predict(pos, log_size, vel, vlog, has_vel, gap):
    """(N, 2) centres and (N,) sizes (sqrt area) predicted `gap` (N,) frames ahead."""
    step, size = predict_step(log_size, vel, vlog, has_vel, gap)
    return pos + step, size


def predict_step(log_size, vel, vlog, has_vel, gap):
    """(N, 2) displacements (centre = pos + displacement) and (N,) sizes `gap` frames ahead:
    `predict` without the positions (a caller that moves pos afterwards adds it again)."""
    g = np.asarray(gap, np.float64)
    v = np.where(has_vel[:, None], vel, 0.0)
    r = np.where(has_vel, vlog, 0.0)
    # np.minimum(np.maximum()): np.clip's values without its Python wrapper (a few us per call)
    return v * g[:, None], np.exp(log_size + np.minimum(np.maximum(r * g, -MAX_SCALE_LOG), MAX_SCALE_LOG))


def update(pos, log_size, vel, vlog, has_vel, z, z_log, gap, momentum: float):
    """New (pos, log_size, vel, vlog) of tracks observed at z (N, 2), z_log (N,) after `gap`
    (N,) frames (>= 1), by the observation-centric re-update of the module docstring."""
    g = np.maximum(np.asarray(gap, np.float64), 1.0)
    s = (z - pos) / g[:, None]
    s_log = (z_log - log_size) / g
    keep = np.where(has_vel, momentum ** g, 0.0)
    return z.copy(), z_log.copy(), s + keep[:, None] * (vel - s), s_log + keep * (vlog - s_log)


def median2(d: np.ndarray) -> np.ndarray:
    """Per-column median of (K, C) values (a sort of the columns: np.median is slower here)."""
    d = np.sort(d, axis=0)
    k = len(d)
    return (d[(k - 1) // 2] + d[k // 2]) / 2


def camera_motion(z, pred, pos, min_tracks: int):
    """From the first-stage matches of tracks seen in the previous frame and moving (z their
    detections' centres, pred their predictions, pos their positions, all (K, 2)):
    (residual, flow), the per-axis medians of z - pred (what the camera changed beyond the
    predictions) and of z - pos (the image motion, for new tracks); None with < min_tracks."""
    if min_tracks <= 0 or len(z) < min_tracks:
        return None
    m = median2(np.concatenate([z - pred, z - pos], 1))  # one sort for both (per column)
    return m[:2], m[2:]


def compensate(pos, has_vel, residual, flow):
    """Positions of tracks left unmatched after the first stage, moved with the camera: by the
    residual where the track has a velocity (it already predicts the old image motion), by
    the whole flow where it has none."""
    return pos + np.where(has_vel[:, None], residual, flow)
