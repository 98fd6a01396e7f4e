"""Pure-pursuit steering on a track's centre line, the steering law of the scripted drivers.

:mod:`mixgail.envs.rccar_driver` (RCCar-v0) and :mod:`mixgail.envs.racing_driver`
(Racing-v0) both steer with it.
"""

from __future__ import annotations

import numpy as np

from mixgail.envs.track import Track

__all__ = ["pure_pursuit_steering"]


def pure_pursuit_steering(
    track: Track,
    xy: np.ndarray,
    yaw: np.ndarray,
    idx: np.ndarray | None,
    lookahead: np.ndarray | float,
    wheelbase: float,
    max_steer: float,
) -> np.ndarray:
    """Pure-pursuit steering angle towards the centre line ``lookahead`` metres ahead.

    The geometry is the rear axle's (``wheelbase / 2`` behind the car's centre ``xy``): for
    a target at distance ``ld`` and bearing ``alpha`` from it, the arc through the target
    has curvature ``2 sin(alpha) / ld`` and a bicycle follows it at
    ``atan(wheelbase * curvature)``. A target behind the rear axle gives full lock towards
    the target's side.

    Args:
        track: the track.
        xy: (B, 2) car centres, m.
        yaw: (B,) headings, rad.
        idx: (B,) centre segments of the previous projection (a hint), or None.
        lookahead: (B,) or scalar distance along the centre line from the car's projection
            to the target, m.
        wheelbase: axle distance, m.
        max_steer: steering limit, rad; the result is clipped to +-max_steer.

    Returns:
        (B,) steering angles, rad (+ left).
    """
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    yaw = np.asarray(yaw, dtype=np.float64).reshape(-1)
    c, s = np.cos(yaw), np.sin(yaw)
    rear = xy - 0.5 * wheelbase * np.stack([c, s], axis=1)
    arc, _, _ = track.project(xy, hint=idx)
    target = track.point_at(arc + np.broadcast_to(lookahead, arc.shape))
    d = target - rear
    # Target in the car frame: x forward, y left.
    lx = c * d[:, 0] + s * d[:, 1]
    ly = -s * d[:, 0] + c * d[:, 1]
    ld2 = np.maximum(lx * lx + ly * ly, 1e-12)
    curvature = 2.0 * ly / ld2  # = 2 sin(alpha) / ld
    delta = np.arctan(wheelbase * curvature)
    # A target behind the car (lx <= 0) means turning round: full lock towards its side.
    behind = lx <= 0.0
    delta = np.where(behind, np.where(ly < 0.0, -max_steer, max_steer), delta)
    return np.clip(delta, -max_steer, max_steer)
