"""Native batched ``mixgail/Racing-v0``: B cars in one :class:`~mixgail.envs.racing.RacingSim`.

``gymnasium.make_vec("mixgail/Racing-v0", num_envs=B, vectorization_mode="vector_entry_point")``
returns :class:`RacingVectorEnv`. It behaves like B single envs under Gymnasium's
``SyncVectorEnv`` with same-step autoreset, only faster:

* ``reset(seed=s)`` seeds sub-env i with ``s + i``; each sub-env draws its starts from its own
  Generator in the same order as the single env, so sub-env i follows the same trajectory as
  ``RacingEnv`` reset with seed ``s + i`` (and reset without a seed after each episode).
* Same-step autoreset: when sub-env i ends at a step, the returned ``obs[i]`` is already the
  first observation of its next episode; ``info["final_obs"]`` (B, 29) float32 holds the
  observation each env reached in this step *before* any reset (for envs that did not end it
  equals ``obs``), with the mask ``info["_final_obs"]`` (B,) of the envs that ended.
  ``info["final_info"]`` holds that step's info arrays before the reset (``{}`` when no env
  ended), mask ``info["_final_info"]``.
* The time limit (``max_episode_steps``, which ``make_vec`` passes from the registration) is
  enforced inside the simulation: truncated is True when an episode reaches it without
  terminating.
* ``info`` values are (B,) arrays, each with a ``_name`` mask (all True), as Gymnasium's
  vector envs lay out per-env info.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from mixgail.envs.racing import (
    ACT_DIM,
    RacingConfig,
    RacingSim,
    action_space,
    check_actions,
    check_render_args,
    draw,
    observation_space,
)
from mixgail.envs.vector_state import Snapshots, sub_env_generators
from mixgail.errors import MixgailError

__all__ = ["RacingVectorEnv"]


class RacingVectorEnv(Snapshots, VectorEnv):
    """B ``mixgail/Racing-v0`` cars stepped together (see the module docstring).

    Args:
        num_envs: B, the number of sub-envs.
        max_episode_steps: time limit per episode (None: none).
        render_mode: None or "rgb_array" (one top view with every car; sub-env 0 in red,
            with its range finder rays).
        render_size: (H, W) of the rendered image.
        render_view: "track" (the whole circuit) or "follow" (a window around sub-env 0).
        **config: the fields of :class:`~mixgail.envs.racing.RacingConfig`, as for the single
            env. Every sub-env drives the same track.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 20,
                "autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, num_envs: int, max_episode_steps: int | None = None,
                 render_mode: str | None = None, render_size: tuple[int, int] = (480, 480),
                 render_view: str = "track", **config: Any):
        check_render_args(render_mode, render_view, self.metadata["render_modes"])
        try:
            self.config = RacingConfig(**config)
        except TypeError as exc:
            raise MixgailError(f"Racing-v0: {exc}") from None
        self.sim = RacingSim(num_envs, self.config, max_episode_steps=max_episode_steps)
        self.track = self.sim.track
        self.num_envs = self.sim.num_envs
        self.max_episode_steps = max_episode_steps
        self.render_mode = render_mode
        self.render_size = (int(render_size[0]), int(render_size[1]))
        self.render_view = render_view
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.config.dt)}
        self.single_observation_space = observation_space()
        self.single_action_space = action_space()
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._rngs: list[np.random.Generator] | None = None
        self._all = np.arange(self.num_envs, dtype=np.int64)
        self._ones = np.ones(self.num_envs, dtype=bool)
        self._trail: list[np.ndarray] = []

    # ------------------------------------------------------------------ seeding
    def _seed(self, seed: int | Sequence[int | None] | None) -> None:
        self._rngs = sub_env_generators(self.num_envs, seed, self._rngs)

    # ------------------------------------------------------------------ snapshots
    def _buffers(self) -> dict[str, np.ndarray]:
        sim = self.sim
        return {"state": sim.state, "fc": sim._fc, "ic": sim._ic, "obs": sim.obs, "rewards": sim.rewards,
                "terminated": sim.terminated, "truncated": sim.truncated, "end": sim.end}

    @property
    def np_random_generators(self) -> list[np.random.Generator]:
        """The per-sub-env Generators (created by the first reset)."""
        if self._rngs is None:
            raise RuntimeError("call reset() first")
        return self._rngs

    # ---------------------------------------------------------------------- API
    def _info(self) -> dict[str, Any]:
        info: dict[str, Any] = self.sim.info()
        for k in list(info):
            info[f"_{k}"] = self._ones.copy()
        return info

    def reset(self, *, seed: int | Sequence[int | None] | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every sub-env (``options`` is accepted and ignored, as by the single env)."""
        self._seed(seed)
        self.sim.reset_envs(self._all, self._rngs)
        self._trail = [self.sim.state[0, :2].copy()]
        return self.sim.obs.copy(), self._info()

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                  np.ndarray, dict[str, Any]]:
        if self._rngs is None:
            raise RuntimeError("RacingVectorEnv: call reset() before step()")
        sim = self.sim
        sim.step(check_actions(actions, (self.num_envs, ACT_DIM)))
        obs = sim.obs.copy()
        rewards = sim.rewards.copy()
        terminated = sim.terminated.copy()
        truncated = sim.truncated.copy()
        ended = terminated | truncated
        if ended.any():
            final_obs = obs.copy()
            final_info = self._info()
            envs = np.flatnonzero(ended)
            sim.reset_envs(envs, self._rngs)
            obs[envs] = sim.obs[envs]
            info = self._info()
            info["final_obs"] = final_obs
            info["final_info"] = final_info
        else:
            info = self._info()
            info["final_obs"] = obs.copy()
            info["final_info"] = {}
        info["_final_obs"] = ended
        info["_final_info"] = ended.copy()
        if self.render_mode is not None:
            self._trail = [] if ended[0] else self._trail
            self._trail.append(sim.state[0, :2].copy())
        return obs, rewards, terminated, truncated, info

    def render(self) -> np.ndarray | None:
        """One top view of the track with every car (sub-env 0 in red, with its rays)."""
        if self.render_mode is None:
            gym.logger.warn("Racing-v0: render() without a render_mode; pass render_mode='rgb_array'")
            return None
        return draw(self.sim, slice(0, self.num_envs), self._trail, self.render_size,
                    self.render_view)
