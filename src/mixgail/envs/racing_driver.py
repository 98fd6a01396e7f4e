"""Scripted driver for ``mixgail/Racing-v0``: pure pursuit plus a curvature speed profile.

It stands in for the paper's expert driver and checks the physics (it has to lap every
built-in track without touching a wall). It reads the simulator's privileged state (pose,
velocities, wheel slip, centre-line position), not the observation.

* **Steering**: pure pursuit (:func:`mixgail.envs.pursuit.pure_pursuit_steering`) on the
  centre line, looking ``lookahead_time`` seconds ahead (at least ``lookahead_min`` metres).
* **Target speed**: a profile along the centre line computed once per track: the cornering
  limit ``v = sqrt(grip mu g / (kappa - grip mu c_down / m))`` (``kappa`` the smoothed
  curvature; downforce makes grip grow with speed), then a backward pass so that the car can
  brake from any point to the next corner's speed at ``brake_decel`` m/s^2. The driver reads
  the profile ``reaction_time`` seconds ahead of the car and multiplies it by
  ``speed_scale``: above 1 it enters corners too fast and slides, spins or hits the wall
  (material for negative demonstrations).
* **Speed control**: PI on the speed error to throttle, proportional braking, with traction
  control (less throttle while the rear wheels spin) and anti-lock (less brake while a wheel
  is locked).
* ``noise``: Gaussian noise of that standard deviation added to all three commands before
  clipping them to the action bounds.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np

from mixgail.envs import car_dynamics as cd
from mixgail.envs.car_dynamics import CarParams
from mixgail.envs.pursuit import pure_pursuit_steering
from mixgail.envs.track import Track
from mixgail.errors import MixgailError

__all__ = ["RacingScriptedDriver", "speed_profile", "track_curvature"]


def track_curvature(track: Track, smooth: float = 10.0) -> np.ndarray:
    """Signed curvature (1/m, + left) at each centre point, averaged over ``smooth`` metres.

    Returns:
        (N,) float64.
    """
    heading = np.arctan2(track.tangent[:, 1], track.tangent[:, 0])
    n = heading.shape[0]
    if track.closed:
        dh = np.angle(np.exp(1j * (np.roll(heading, -1) - np.roll(heading, 1))))
        ds = np.roll(track.s, -1) - np.roll(track.s, 1)
        ds[0] += track.length
        ds[-1] += track.length
    else:
        dh = np.zeros(n)
        ds = np.ones(n)
        dh[1:-1] = np.angle(np.exp(1j * (heading[2:] - heading[:-2])))
        ds[1:-1] = track.s[2:] - track.s[:-2]
    kappa = dh / ds
    spacing = track.length / n
    half = max(round(0.5 * smooth / spacing), 0)
    if half == 0:
        return kappa
    kernel = np.ones(2 * half + 1) / (2 * half + 1)
    if track.closed:
        padded = np.concatenate([kappa[-half:], kappa, kappa[:half]])
    else:
        padded = np.concatenate([np.full(half, kappa[0]), kappa, np.full(half, kappa[-1])])
    return np.convolve(padded, kernel, mode="valid")


def speed_profile(track: Track, car: CarParams, grip: float = 0.7, brake_decel: float = 8.0,
                  v_max: float = 95.0) -> np.ndarray:
    """Target speed (m/s) at each centre point: cornering limit, then braking look-ahead.

    Args:
        grip: the fraction of the tyres' friction the driver uses in corners.
        brake_decel: the deceleration the driver plans with, m/s^2.
        v_max: cap (m/s) where the track is straight.

    Returns:
        (N,) float64: ``v[i]`` is the fastest speed at point ``i`` from which the car can still
        brake at ``brake_decel`` to every later point's cornering speed.
    """
    kappa = np.abs(track_curvature(track))
    mu = grip * car.mu
    # m v^2 kappa = mu (m g + c_down v^2)  =>  v^2 = mu g / (kappa - mu c_down / m).
    denom = kappa - mu * car.downforce / car.mass
    with np.errstate(divide="ignore"):
        v = np.where(denom > 0, np.sqrt(mu * cd.GRAVITY / np.maximum(denom, 1e-12)), v_max)
    v = np.minimum(v, v_max)
    n = v.shape[0]
    seg = np.diff(np.append(track.s, track.length)) if track.closed else np.diff(track.s)
    # Backward pass: v[i]^2 <= v[i+1]^2 + 2 a ds. Twice round a closed track for the wrap.
    laps = 2 if track.closed else 1
    for _ in range(laps):
        for i in range(n - 2 if not track.closed else n - 1, -1, -1):
            j = (i + 1) % n
            ds = seg[i]
            v[i] = min(v[i], math.sqrt(v[j] * v[j] + 2.0 * brake_decel * ds))
    return v


def _sims(env: Any) -> list[Any]:
    """The :class:`~mixgail.envs.racing.RacingSim` objects behind ``env`` (a single env,
    wrapped or not, a native batched env, or a SyncVectorEnv of single envs)."""
    from mixgail.envs.racing import RacingSim

    if isinstance(env, gym.vector.SyncVectorEnv):
        bases = [e.unwrapped for e in env.envs]
    elif isinstance(env, gym.vector.AsyncVectorEnv):
        raise MixgailError("the scripted driver reads the simulator state: use the native "
                           "batched env or a SyncVectorEnv, not an AsyncVectorEnv")
    else:
        bases = [env.unwrapped]
    sims = [getattr(b, "sim", None) for b in bases]
    if not all(isinstance(s, RacingSim) for s in sims):
        raise MixgailError(f"RacingScriptedDriver drives mixgail/Racing-v0 envs, "
                           f"not {type(bases[0]).__name__}")
    return sims


class RacingScriptedDriver:
    """Pure-pursuit steering plus speed-profile throttle/brake for Racing-v0 (see the module
    docstring).

    Args:
        env: a Racing-v0 env: single (``gym.make``, wrapped or not), native batched
            (``gym.make_vec``) or a ``SyncVectorEnv`` of single envs.
        noise: standard deviation of the Gaussian noise added to each command.
        speed_scale: multiplier of the target speed profile (> 1: too fast into corners).
        seed: seed of the noise generator.
        grip, brake_decel: see :func:`speed_profile`.
        lookahead_time, lookahead_min: pure-pursuit look-ahead, ``max(min, time * speed)`` m.
        reaction_time: how far ahead (s at the current speed) the target speed is read.

    Calling it with observations ``(B, 29)`` returns actions ``(B, 3)`` float32 for the env's
    current state; a single env's ``(29,)`` gives ``(3,)``.
    """

    def __init__(self, env: Any, noise: float = 0.0, speed_scale: float = 1.0,
                 seed: int | None = None, *, grip: float = 0.7, brake_decel: float = 8.0,
                 lookahead_time: float = 0.45, lookahead_min: float = 8.0,
                 reaction_time: float = 0.3):
        for name, v, lo in (("noise", noise, 0.0), ("grip", grip, None),
                            ("brake_decel", brake_decel, None), ("speed_scale", speed_scale, None),
                            ("lookahead_time", lookahead_time, 0.0),
                            ("lookahead_min", lookahead_min, None),
                            ("reaction_time", reaction_time, 0.0)):
            ok = isinstance(v, (int, float, np.integer, np.floating)) and math.isfinite(v)
            ok = ok and (v >= lo if lo is not None else v > 0)
            if not ok:
                bound = f">= {lo}" if lo is not None else "> 0"
                raise MixgailError(f"{name} must be a finite number {bound}, got {v!r}")
        self.sims = _sims(env)
        sim0 = self.sims[0]
        self.track: Track = sim0.track
        self.car: CarParams = sim0.car
        self.dt = sim0.config.dt
        self.noise = float(noise)
        self.speed_scale = float(speed_scale)
        self.lookahead_time = float(lookahead_time)
        self.lookahead_min = float(lookahead_min)
        self.reaction_time = float(reaction_time)
        self.profile = speed_profile(self.track, self.car, grip=grip, brake_decel=brake_decel)
        self.num_envs = sum(s.num_envs for s in self.sims)
        self.rng = np.random.default_rng(seed)
        self._integral = np.zeros(self.num_envs)

    # PI speed controller gains (throttle per m/s of error, per m of integrated error) and the
    # brake gain; the integral supplies the throttle that holds a speed against drag.
    KP, KI, KB = 0.25, 0.15, 0.3
    # Gain of the yaw-rate correction of the steering (rad per unit curvature x wheelbase).
    K_YAW = 1.5
    # Rear slip angle (rad) up to which the stability control leaves the pedals alone.
    REAR_SLIP_OK = 0.06

    def target_speed(self, s: np.ndarray, speed: np.ndarray) -> np.ndarray:
        """Target speed (m/s) for cars at arc length ``s`` (B,) moving at ``speed`` (B,)."""
        tr = self.track
        ahead = s + self.reaction_time * np.maximum(speed, 0.0)
        if tr.closed:
            ahead = np.mod(ahead, tr.length)
            v = np.interp(ahead, np.append(tr.s, tr.length), np.append(self.profile,
                                                                       self.profile[0]))
        else:
            v = np.interp(ahead, tr.s, self.profile)
        return self.speed_scale * v

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs)
        single = obs.ndim == 1
        b = 1 if single else obs.shape[0]
        if b != self.num_envs:
            raise ValueError(f"scripted driver: obs has {b} rows for {self.num_envs} envs")
        if len(self.sims) == 1:
            sim = self.sims[0]
            st, s, idx, elapsed = sim.state, sim.s, sim.idx, sim.elapsed
        else:
            st = np.concatenate([m.state for m in self.sims])
            s = np.concatenate([m.s for m in self.sims])
            idx = np.concatenate([m.idx for m in self.sims])
            elapsed = np.concatenate([m.elapsed for m in self.sims])
        car = self.car
        speed = st[:, cd.VX]
        vy, r = st[:, cd.VY], st[:, cd.YAW_RATE]
        vref = np.maximum(np.abs(speed), 1.0)
        # Steering: pure pursuit on the centre line gives the path curvature to follow; a
        # yaw-rate term corrects for tyre slip: more lock when the car turns less than that
        # curvature (understeer), counter-steer when it turns more (oversteer).
        look = np.maximum(self.lookahead_min, self.lookahead_time * np.abs(speed))
        delta = pure_pursuit_steering(self.track, st[:, [cd.X, cd.Y]], st[:, cd.YAW], idx, look,
                                      car.wheelbase, car.max_steer)
        turning = car.wheelbase * r / np.maximum(np.abs(speed), 5.0)
        delta = delta + self.K_YAW * (np.tan(delta) - turning)
        steer = delta / car.max_steer
        # Speed: PI to throttle, P to brake.
        error = self.target_speed(s, speed) - speed
        self._integral[elapsed == 0] = 0.0  # a new episode (just reset)
        u = self.KP * error + self._integral
        # Integrate only while the throttle is not saturated (anti-windup) and not braking.
        grow = (u > 0.0) & (u < 1.0)
        self._integral = np.clip(self._integral + grow * self.KI * error * self.dt, 0.0, 1.0)
        throttle = np.clip(u, 0.0, 1.0)
        brake = np.clip(-self.KB * error, 0.0, 1.0) * (error < 0.0)
        # Grip budget: brake less the harder the car corners or is about to (friction circle).
        a_lat = np.maximum(np.abs(speed * r), speed * speed * np.abs(np.tan(delta)) / car.wheelbase)
        a_max = car.mu * cd.GRAVITY
        brake = brake * np.sqrt(np.clip(1.0 - (a_lat / a_max) ** 2, 0.1, 1.0))
        # Stability control: no power and no brake while the rear tyres slide sideways.
        alpha_r = np.abs(np.arctan2(vy - car.cg_to_rear * r, vref))
        calm = np.clip(1.0 - (alpha_r - self.REAR_SLIP_OK) / 0.04, 0.0, 1.0)
        throttle = throttle * calm
        brake = brake * calm
        # Traction control and anti-lock, from the axles' sliding flags.
        throttle = np.where(st[:, cd.SLIDE_R] > 0.0, 0.3 * throttle, throttle)
        locked = (st[:, cd.SLIDE_F] < 0.0) | (st[:, cd.SLIDE_R] < 0.0)
        brake = np.where(locked, 0.5 * brake, brake)
        actions = np.stack([steer, throttle, brake], axis=1)
        if self.noise > 0.0:
            actions = actions + self.rng.normal(0.0, self.noise, size=actions.shape)
        actions = np.clip(actions, [-1.0, 0.0, 0.0], [1.0, 1.0, 1.0]).astype(np.float32)
        return actions[0] if single else actions
