"""Scripted drivers: pure-pursuit steering on the centre line (the "human driver" stand-in).

The paper's RC car expert was a person with a remote control; here a pure-pursuit driver
with privileged access to the car's pose plays that part. It reads the simulator state (not
the observation) and aims at the point ``lookahead`` metres further along the centre line.
Gaussian action noise (``noise``) turns it into a sloppy driver whose crashes serve as
negative demonstrations.

:func:`make_scripted_driver` works for the native batched envs, single envs (wrapped or not)
and Gymnasium ``SyncVectorEnv``s of single envs. For Racing-v0 envs it hands over to
:class:`mixgail.envs.racing_driver.RacingScriptedDriver` (pure pursuit plus speed control),
for Torcs-v0 to :class:`mixgail.envs.torcs.driver.TorcsScriptedDriver`. It is the top of the
drivers: they share the steering law of :mod:`mixgail.envs.pursuit` and never import it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

from mixgail.envs.pursuit import pure_pursuit_steering  # re-exported: it was defined here first
from mixgail.errors import MixgailError

__all__ = ["RCCarScriptedDriver", "make_scripted_driver", "pure_pursuit_steering"]

Driver = Callable[[np.ndarray], np.ndarray]


class _SimState:
    """Reads poses from one batched sim, or gathers them from several single-env sims."""

    def __init__(self, sims: list[Any]):
        self.sims = sims
        self.track = sims[0].track
        self.config = sims[0].config

    @property
    def num_envs(self) -> int:
        return sum(s.num_envs for s in self.sims)

    def gather(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if len(self.sims) == 1:
            s = self.sims[0]
            return np.stack([s.x, s.y], axis=1), s.yaw, s.idx
        xy = np.concatenate([np.stack([s.x, s.y], axis=1) for s in self.sims])
        return xy, np.concatenate([s.yaw for s in self.sims]), np.concatenate(
            [s.idx for s in self.sims])


class RCCarScriptedDriver:
    """Pure-pursuit driver for ``mixgail/RCCar-v0`` (single, batched or Sync-vectorised).

    Args:
        sims: the RCCarSim objects to read (one per batch).
        noise: standard deviation of Gaussian noise added to the steering command (before
            clipping to [-1, 1]).
        lookahead: pure-pursuit look-ahead along the centre line, m (default: 0.3 m plus
            0.3 s at the car's speed).
        seed: seed of the noise generator.
    """

    def __init__(self, sims: list[Any], noise: float = 0.0, lookahead: float | None = None,
                 seed: int | None = None):
        self.state = _SimState(sims)
        cfg = self.state.config
        self.noise = float(noise)
        self.lookahead = 0.3 + 0.3 * cfg.speed if lookahead is None else float(lookahead)
        self.rng = np.random.default_rng(seed)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs)
        single = obs.ndim == 1
        b = 1 if single else obs.shape[0]
        if b != self.state.num_envs:
            raise ValueError(f"scripted driver: obs has {b} rows for {self.state.num_envs} envs")
        cfg = self.state.config
        xy, yaw, idx = self.state.gather()
        steer = pure_pursuit_steering(self.state.track, xy, yaw, idx, self.lookahead,
                                      cfg.wheelbase, cfg.max_steer)
        actions = steer / cfg.max_steer
        if self.noise > 0:
            actions = actions + self.rng.normal(0.0, self.noise, size=actions.shape)
        actions = np.clip(actions, -1.0, 1.0).astype(np.float32)[:, None]
        return actions[0] if single else actions


def _base_envs(env: Any) -> list[Any]:
    """The unwrapped envs behind ``env``: itself (batched or single) or a Sync env's list."""
    if isinstance(env, gym.vector.SyncVectorEnv):
        return [e.unwrapped for e in env.envs]
    if isinstance(env, gym.vector.AsyncVectorEnv):
        raise MixgailError("the scripted driver reads the simulator state: use the native "
                           "batched env or a SyncVectorEnv, not an AsyncVectorEnv")
    return [env.unwrapped]


def make_scripted_driver(env: Any, noise: float = 0.0, speed_scale: float = 1.0,
                         seed: int | None = None) -> Driver:
    """A scripted driver for ``env``: ``driver(obs (B, D)) -> actions (B, A)``.

    For a single env ``obs`` may also be (D,) and the actions are then (A,).

    Args:
        env: a built-in env: single (``gym.make``), native batched (``gym.make_vec``) or a
            ``SyncVectorEnv`` of single envs.
        noise: Gaussian action noise sigma (sloppy drives make negative demonstrations).
        speed_scale: target speed multiplier (Racing-v0: > 1 drives into corners too fast).
            RCCar-v0 runs at a constant speed set by the env, so anything but 1.0 is an error
            there: set ``speed=`` on the env instead.
        seed: seed of the noise.

    Raises:
        MixgailError: an env that is not a built-in one, or an invalid argument.
    """
    if not (np.isfinite(noise) and noise >= 0):
        raise MixgailError(f"noise must be a finite number >= 0, got {noise!r}")
    if not (np.isfinite(speed_scale) and speed_scale > 0):
        raise MixgailError(f"speed_scale must be a finite number > 0, got {speed_scale!r}")
    bases = _base_envs(env)
    module = type(bases[0]).__module__
    if module.startswith("mixgail.envs.torcs"):
        from mixgail.envs.torcs.driver import TorcsScriptedDriver  # lazy: needs TORCS only here

        return TorcsScriptedDriver(env, noise=noise, speed_scale=speed_scale, seed=seed)
    if module.startswith("mixgail.envs.racing"):
        from mixgail.envs.racing_driver import (
            RacingScriptedDriver,  # lazy: optional module
        )

        return RacingScriptedDriver(env, noise=noise, speed_scale=speed_scale, seed=seed)
    from mixgail.envs.rccar import RCCarEnv
    from mixgail.envs.rccar_vector import RCCarVectorEnv

    if not all(isinstance(b, (RCCarEnv, RCCarVectorEnv)) for b in bases):
        raise MixgailError(f"no scripted driver for {type(bases[0]).__name__}; it drives the "
                           "built-in envs mixgail/RCCar-v0 and mixgail/Racing-v0")
    if speed_scale != 1.0:
        raise MixgailError("RCCar-v0 drives at a constant speed: speed_scale must be 1.0 "
                           "(set speed= on the env to change it)")
    return RCCarScriptedDriver([b.sim for b in bases], noise=noise, seed=seed)
