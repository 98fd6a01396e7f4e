"""Native batched ``mixgail/RCCar-v0``: B cars in one :class:`~mixgail.envs.rccar.RCCarSim`.

``gymnasium.make_vec("mixgail/RCCar-v0", num_envs=B, vectorization_mode="vector_entry_point")``
returns :class:`RCCarVectorEnv`. It behaves like B single envs under Gymnasium's
``SyncVectorEnv`` with same-step autoreset, only faster:

* ``reset(seed=s)`` seeds sub-env i with ``s + i``; each sub-env draws its starts from its own
  Generator in the same order as the single env, so sub-env i follows the same trajectory as
  ``RCCarEnv`` reset with seed ``s + i`` (and reset without a seed after each episode).
* Same-step autoreset: when sub-env i ends at a step, the returned ``obs[i]`` is already the
  first observation of its next episode; ``info["final_obs"]`` (B, D) float32 holds the
  observation each env reached in this step *before* any reset (for envs that did not end it
  equals ``obs``), with the mask ``info["_final_obs"]`` (B,) of the envs that ended.
  ``info["final_info"]`` holds that step's info arrays before the reset, mask
  ``info["_final_info"]``.
* The time limit (``max_episode_steps``, which ``make_vec`` passes from the registration) is
  enforced here: truncated is True when an episode reaches it without terminating.
* ``info`` values are (B,) arrays, each with a ``_name`` mask (all True), as Gymnasium's
  vector envs lay out per-env info.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from mixgail.envs.rccar import RCCarConfig, RCCarSim, check_actions
from mixgail.envs.render import render_top_view
from mixgail.envs.vector_state import Snapshots, sub_env_generators
from mixgail.errors import MixgailError

__all__ = ["RCCarVectorEnv"]

_INFO_KEYS = ("wall_index", "progress", "collision")


class RCCarVectorEnv(Snapshots, VectorEnv):
    """B ``mixgail/RCCar-v0`` cars stepped together (see the module docstring).

    Args:
        num_envs: B, the number of sub-envs.
        max_episode_steps: time limit per episode (None: none).
        render_mode: None or "rgb_array" (one top view with every car; the first is red).
        render_size: (H, W) of the rendered image.
        **config: the fields of :class:`~mixgail.envs.rccar.RCCarConfig`, as for the single
            env. Every sub-env drives the same track.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 10,
                                          "autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, num_envs: int, max_episode_steps: int | None = None,
                 render_mode: str | None = None, render_size: tuple[int, int] = (400, 400),
                 **config: Any):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise MixgailError(
                f"RCCar-v0: unknown render_mode {render_mode!r}; use one of "
                f"{self.metadata['render_modes']} or None"
            )
        if max_episode_steps is not None and not (
            isinstance(max_episode_steps, (int, np.integer)) and max_episode_steps >= 1
        ):
            raise MixgailError(f"max_episode_steps must be an int >= 1 or None, got "
                               f"{max_episode_steps!r}")
        try:
            self.config = RCCarConfig(**config)
        except TypeError as exc:
            raise MixgailError(f"RCCar-v0: {exc}") from None
        self.sim = RCCarSim(num_envs, self.config)
        self.track = self.sim.track
        self.num_envs = self.sim.num_envs
        self.max_episode_steps = None if max_episode_steps is None else int(max_episode_steps)
        self.render_mode = render_mode
        self.render_size = tuple(render_size)
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.config.dt)}
        n = self.config.num_rays
        self.single_observation_space = spaces.Box(0.0, 1.0, shape=(n,), dtype=np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._rngs: list[np.random.Generator] | None = None
        self._all = np.arange(self.num_envs, dtype=np.int64)
        self._ones = np.ones(self.num_envs, dtype=bool)
        self._trail: list[np.ndarray] = []

    # ------------------------------------------------------------------ seeding
    def _seed(self, seed: int | Sequence[int | None] | None) -> None:
        self._rngs = sub_env_generators(self.num_envs, seed, self._rngs)

    @property
    def np_random_generators(self) -> list[np.random.Generator]:
        """The per-sub-env Generators (created by the first reset)."""
        if self._rngs is None:
            raise RuntimeError("call reset() first")
        return self._rngs

    # ------------------------------------------------------------------ snapshots
    def _buffers(self) -> dict[str, np.ndarray]:
        sim = self.sim
        return {"f": sim._f, "n": sim._n, "b": sim._b, "obs": sim.obs}

    # ---------------------------------------------------------------------- API
    def _info(self) -> dict[str, Any]:
        sim = self.sim
        info: dict[str, Any] = {
            "wall_index": sim.wall.copy(), "progress": sim.progress.copy(),
            "collision": sim.collision.copy(),
        }
        for k in _INFO_KEYS:
            info[f"_{k}"] = self._ones.copy()
        return info

    def reset(self, *, seed: int | Sequence[int | None] | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        self._seed(seed)
        self.sim.reset_envs(self._all, self._rngs)
        self._trail = [self.sim.poses[0, :2].copy()]
        return self.sim.obs.copy(), self._info()

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                  np.ndarray, dict[str, Any]]:
        if self._rngs is None:
            raise RuntimeError("RCCarVectorEnv: call reset() before step()")
        a = check_actions(actions, (self.num_envs, 1))
        sim = self.sim
        rewards, terminated = sim.step(a[:, 0])
        rewards = rewards.copy()
        terminated = terminated.copy()
        if self.max_episode_steps is not None:
            truncated = (sim.elapsed >= self.max_episode_steps) & ~terminated
        else:
            truncated = np.zeros(self.num_envs, dtype=bool)
        ended = terminated | truncated
        # final_obs / final_info: the state reached in this step, before any reset.
        final_obs = sim.obs.copy()
        final_info = self._info()
        if ended.any():
            sim.reset_envs(np.flatnonzero(ended), self._rngs)
        obs = sim.obs.copy()
        info = self._info()  # after the resets (fresh arrays: nothing aliases final_info)
        info["final_obs"] = final_obs
        info["_final_obs"] = ended
        info["final_info"] = final_info
        info["_final_info"] = ended.copy()
        if self.render_mode is not None:
            self._trail = [] if ended[0] else self._trail
            self._trail.append(sim.poses[0, :2].copy())
        return obs, rewards, terminated, truncated, info

    def render(self) -> np.ndarray | None:
        """One top view of the track with every car (sub-env 0 in red, with its rays)."""
        if self.render_mode is None:
            gym.logger.warn("RCCar-v0: render() without a render_mode; pass render_mode='rgb_array'")
            return None
        return render_top_view(self.track, self.sim.poses, rays=self.sim.ray_ends(slice(0, 1)),
                               size=self.render_size,
                               trail=np.asarray(self._trail))
