"""Constant-speed kinematic RC car with steering angle and steering rate limits.

The model is the kinematic bicycle referenced at the car's centre (rear and front axles at
``wheelbase / 2`` behind and ahead of it). With a steering angle ``delta`` the centre moves
at the slip angle ``beta = atan(tan(delta) / 2)`` to the body and the body turns at
``yaw_rate = speed * sin(beta) / (wheelbase / 2)``. The steering servo moves towards the
commanded angle at most ``max_steer_rate * dt`` per step; the car then drives one step on
the exact circular arc for the new steering angle (no integration error, whatever ``dt``).

The speed is constant, as in the paper's RC car experiment, where the only action was the
steering.
"""

from __future__ import annotations

import numba as nb
import numpy as np

__all__ = ["drive_arc", "steer_servo", "turning_radius"]


@nb.njit(cache=True, inline="always")
def steer_servo(steer: float, command: float, max_steer: float, max_rate_step: float) -> float:
    """New steering angle: towards ``command * max_steer`` (command in [-1, 1]), moving at
    most ``max_rate_step`` radians."""
    target = command * max_steer
    delta = target - steer
    if delta > max_rate_step:
        delta = max_rate_step
    elif delta < -max_rate_step:
        delta = -max_rate_step
    return steer + delta


@nb.njit(cache=True, inline="always")
def drive_arc(x: float, y: float, yaw: float, steer: float, speed: float, wheelbase: float,
              dt: float) -> tuple[float, float, float]:
    """Pose after driving ``dt`` seconds at ``speed`` with a fixed steering angle."""
    beta = np.arctan(0.5 * np.tan(steer))
    omega = speed * np.sin(beta) / (0.5 * wheelbase)  # yaw rate, rad/s
    theta = yaw + beta  # direction of travel of the centre
    turn = omega * dt
    if abs(turn) < 1e-9:
        x += speed * dt * np.cos(theta)
        y += speed * dt * np.sin(theta)
    else:
        r = speed / omega  # signed radius of the centre's path
        x += r * (np.sin(theta + turn) - np.sin(theta))
        y += r * (np.cos(theta) - np.cos(theta + turn))
    yaw += turn
    # Keep yaw in (-pi, pi]: float precision stays uniform over long drives.
    if yaw > np.pi:
        yaw -= 2.0 * np.pi
    elif yaw <= -np.pi:
        yaw += 2.0 * np.pi
    return x, y, yaw


def turning_radius(steer: float, wheelbase: float) -> float:
    """Radius (m) of the circle the car's centre follows at steering angle ``steer``."""
    beta = np.arctan(0.5 * np.tan(abs(steer)))
    return float(np.inf) if beta == 0 else float(0.5 * wheelbase / np.sin(beta))
