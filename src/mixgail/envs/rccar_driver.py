"""Scripted driver for ``mixgail/RCCar-v0``: pure-pursuit steering on the centre line.

The paper's RC car expert was a person with a remote control; here a pure-pursuit driver
with privileged access to the car's pose plays that part. It reads the simulator state (not
the observation) and aims at the point ``lookahead`` metres further along the centre line.
Gaussian action noise (``noise``) turns it into a sloppy driver whose crashes serve as
negative demonstrations. :func:`make_rccar_driver` is the factory that the env's profile
names (``mixgail.envs.scripted.make_scripted_driver`` finds it there).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from mixgail.envs.pursuit import pure_pursuit_steering
from mixgail.envs.rccar import RCCarEnv
from mixgail.envs.rccar_vector import RCCarVectorEnv
from mixgail.errors import MixgailError

__all__ = ["RCCarScriptedDriver", "make_rccar_driver"]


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


def make_rccar_driver(env: Any, noise: float = 0.0, speed_scale: float = 1.0,
                      seed: int | None = None) -> RCCarScriptedDriver:
    """The :class:`RCCarScriptedDriver` of ``env``: a single env (wrapped or not), the native
    batch or a ``SyncVectorEnv`` of single envs.

    Raises:
        MixgailError: ``env`` is no RCCar-v0 env, or ``speed_scale`` is not 1 (the car's speed
            is the env's ``speed=``).
    """
    if isinstance(env, gym.vector.SyncVectorEnv):
        bases = [e.unwrapped for e in env.envs]
    else:
        bases = [env.unwrapped]
    if not all(isinstance(b, (RCCarEnv, RCCarVectorEnv)) for b in bases):
        raise MixgailError(f"RCCarScriptedDriver drives mixgail/RCCar-v0 envs, "
                           f"not {type(bases[0]).__name__}")
    if speed_scale != 1.0:
        raise MixgailError("RCCar-v0 drives at a constant speed: speed_scale must be 1.0 "
                           "(set speed= on the env to change it)")
    return RCCarScriptedDriver([b.sim for b in bases], noise=noise, seed=seed)
