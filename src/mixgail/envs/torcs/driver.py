"""A scripted driver for ``mixgail/Torcs-v0`` that works from what the robot sends.

Racing-v0's driver reads the simulator's privileged state; TORCS's state stays inside TORCS.
This driver uses only the 29 sensor values and the raw values of the robot's last reply: the
forward speed, the lateral offset, the track curvature every 10 m ahead of the car
(``info["curvature_ahead"]``) and three car constants (steering lock, wheelbase, wheel radius).

* **Steering**: pure pursuit on the centre line. The target lies ``L = max(lookahead_min,
  lookahead_time * v)`` m ahead; in the car's frame its bearing is the track angle plus the
  lateral offset it has to make up, bent by the curvature ahead (a point ``L`` m along an arc
  of curvature ``k`` lies ``k L^2 / 2`` to its side). The arc through it has curvature
  ``2 sin(bearing) / L``, which the front wheels follow at ``atan(wheelbase * curvature)``.
* **Target speed**: for every curvature sample ``k_j`` at ``d_j`` m ahead, the cornering
  limit ``sqrt(grip * g / |k_j|)`` and the speed from which the car can still brake to it at
  ``brake_decel``; the minimum over the samples, times ``speed_scale`` (> 1 enters the corners
  too fast: material for negative demonstrations). ``grip`` and ``brake_decel`` are what the
  car can do on asphalt (TORCS friction coefficient ``ASPHALT_FRICTION`` = 1.2); on a
  looser surface ahead (the robot's ``friction_ahead``: dirt and sand 0.6-0.9) both scale
  down with the friction.
* **Pedals**: proportional throttle and brake on the speed error, with traction control (less
  throttle while the driven wheels spin faster than the car moves).
* ``noise``: Gaussian noise of that standard deviation on the three commands.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np

from mixgail.errors import MixgailError

__all__ = ["TorcsScriptedDriver"]

_G = 9.81
ASPHALT_FRICTION = 1.2
"""The friction coefficient of TORCS's asphalt surfaces (data/tracks/surfaces.xml), on which
``grip`` and ``brake_decel`` hold unscaled."""


class _Sources:
    """Where the last raw values of each sub-env live (single, native vector, Sync)."""

    def __init__(self, env: Any):
        from mixgail.envs.torcs.env import TorcsEnv
        from mixgail.envs.torcs.vector import TorcsVectorEnv

        if isinstance(env, gym.vector.SyncVectorEnv):
            bases = [e.unwrapped for e in env.envs]
        elif isinstance(env, gym.vector.AsyncVectorEnv):
            raise MixgailError("the scripted driver reads the robot's last reply: use the native "
                               "vector env or a SyncVectorEnv, not an AsyncVectorEnv")
        else:
            bases = [env.unwrapped]
        if len(bases) == 1 and isinstance(bases[0], TorcsVectorEnv):
            self.vector = bases[0]
            self.singles: list[Any] = []
            self.num_envs = self.vector.num_envs
        elif all(isinstance(b, TorcsEnv) for b in bases):
            self.vector = None
            self.singles = bases
            self.num_envs = len(bases)
        else:
            raise MixgailError(f"TorcsScriptedDriver drives mixgail/Torcs-v0 envs, "
                               f"not {type(bases[0]).__name__}")

    def names(self) -> tuple[str, ...]:
        w = self.vector.workers[0] if self.vector is not None else self.singles[0].worker
        if w.hello is None:
            raise RuntimeError("reset the env before asking the driver for actions")
        return w.hello.raw_names

    def raw(self) -> np.ndarray:
        """(B, R) raw values of the replies behind the last observations."""
        if self.vector is not None:
            return self.vector._raw
        return np.stack([b.worker._raw for b in self.singles])


class TorcsScriptedDriver:
    """Pure pursuit plus a curvature speed profile, from the sensors (module docstring).

    Args:
        env: a Torcs-v0 env: single (``gym.make``, wrapped or not), native vector
            (``gym.make_vec``) or a ``SyncVectorEnv`` of single envs. Reset it first.
        noise: standard deviation of the Gaussian noise added to each command.
        speed_scale: multiplier of the target speed (> 1: too fast into corners).
        seed: seed of the noise generator.
        grip: lateral acceleration the driver plans with on asphalt, in g.
        brake_decel: deceleration the driver plans with on asphalt, m/s^2 (both scale with
            the friction ahead on looser surfaces).
        lookahead_time, lookahead_min: pure-pursuit look-ahead ``max(min, time * v)`` m.
        v_max: cap on the target speed, m/s.

    Calling it with observations ``(B, 29)`` returns actions ``(B, 3)`` float32 for the env's
    current state; a single env's ``(29,)`` gives ``(3,)``.
    """

    def __init__(self, env: Any, noise: float = 0.0, speed_scale: float = 1.0,
                 seed: int | None = None, *, grip: float = 1.0, brake_decel: float = 9.0,
                 lookahead_time: float = 0.6, lookahead_min: float = 6.0, v_max: float = 85.0):
        for name, v, lo in (("noise", noise, 0.0), ("speed_scale", speed_scale, None),
                            ("grip", grip, None), ("brake_decel", brake_decel, None),
                            ("lookahead_time", lookahead_time, 0.0),
                            ("lookahead_min", lookahead_min, None), ("v_max", v_max, None)):
            ok = isinstance(v, (int, float, np.integer, np.floating)) and math.isfinite(v)
            ok = ok and (v >= lo if lo is not None else v > 0)
            if not ok:
                bound = f">= {lo}" if lo is not None else "> 0"
                raise MixgailError(f"{name} must be a finite number {bound}, got {v!r}")
        self.sources = _Sources(env)
        self.num_envs = self.sources.num_envs
        self.noise = float(noise)
        self.speed_scale = float(speed_scale)
        self.grip = float(grip)
        self.brake_decel = float(brake_decel)
        self.lookahead_time = float(lookahead_time)
        self.lookahead_min = float(lookahead_min)
        self.v_max = float(v_max)
        self.rng = np.random.default_rng(seed)
        self._idx: dict[str, int] | None = None

    def _index(self) -> dict[str, int]:
        if self._idx is None:
            names = self.sources.names()
            self._idx = {n: i for i, n in enumerate(names)}
            curv = [i for n, i in self._idx.items() if n.startswith("curv_")]
            self._curv = np.asarray(curv)
            self._curv_d = np.asarray([float(names[i][5:]) for i in curv])
        return self._idx

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float64)
        single = obs.ndim == 1
        obs2 = obs.reshape(-1, obs.shape[-1])
        if obs2.shape[0] != self.num_envs:
            raise ValueError(f"scripted driver: obs has {obs2.shape[0]} rows for "
                             f"{self.num_envs} envs")
        idx = self._index()
        raw = self.sources.raw()
        v = raw[:, idx["speed_x"]]
        e = raw[:, idx["to_middle"]]
        kappa = raw[:, self._curv]  # (B, K) curvature at d_j ahead
        wheelbase = raw[:, idx["wheelbase"]]
        lock = np.maximum(raw[:, idx["steer_lock"]], 1e-3)
        angle = obs2[:, 0] * math.pi
        # --- steering: pure pursuit on the centre line.
        look = np.maximum(self.lookahead_min, self.lookahead_time * np.abs(v))
        near = self._curv_d <= np.max(look) + 1e-9
        k_near = np.array([np.mean(kappa[b, self._curv_d <= look[b] + 1e-9]) for b in
                           range(kappa.shape[0])]) if not near.all() else kappa.mean(axis=1)
        bearing = angle + np.arctan2(0.5 * k_near * look * look - e, look)
        curvature = 2.0 * np.sin(bearing) / look
        delta = np.arctan(wheelbase * curvature)
        steer = delta / lock
        # --- speed: the slowest corner ahead, braking distance included, on the loosest
        # surface ahead (friction below asphalt's scales grip and braking alike).
        surface = np.clip(raw[:, idx["friction_ahead"]] / ASPHALT_FRICTION, 0.05, 1.0)[:, None]
        k_abs = np.maximum(np.abs(kappa), 1e-6)
        v_corner = np.minimum(np.sqrt(surface * self.grip * _G / k_abs), self.v_max)
        reach = np.maximum(self._curv_d[None, :] - 0.5 * np.abs(v[:, None]) * 0.2, 0.0)
        v_allowed = np.sqrt(v_corner ** 2 + 2.0 * surface * self.brake_decel * reach).min(axis=1)
        target = self.speed_scale * np.minimum(v_allowed, self.v_max)
        err = target - v
        throttle = np.clip(0.25 * err + 0.2, 0.0, 1.0) * (err > -1.0)
        brake = np.clip(-0.15 * err, 0.0, 1.0) * (err < -1.0)
        # Traction control: the driven (rear) wheels faster than the car by > 15 %.
        radius = raw[:, idx["wheel_radius"]]
        rear = 0.5 * (obs2[:, 26] + obs2[:, 27]) * 100.0 * radius
        spin = rear > np.maximum(1.15 * v, v + 2.0)
        throttle = np.where(spin, 0.3 * throttle, throttle)
        actions = np.stack([steer, throttle, brake], axis=1)
        if self.noise > 0.0:
            actions = actions + self.rng.normal(0.0, self.noise, size=actions.shape)
        actions = np.clip(actions, [-1.0, 0.0, 0.0], [1.0, 1.0, 1.0]).astype(np.float32)
        return actions[0] if single else actions
