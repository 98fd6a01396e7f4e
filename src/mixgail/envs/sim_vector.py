"""The native batched env of a batch simulation: B sub-envs stepped by one sim, same-step autoreset.

:class:`SimVectorEnv` is the part that ``RCCarVectorEnv`` and ``RacingVectorEnv`` share; each
subclass adds its config, spaces, actions check, info and drawing. It behaves like B single
envs under Gymnasium's ``SyncVectorEnv`` with same-step autoreset, only faster:

* ``reset(seed=s)`` seeds sub-env i with ``s + i``; each sub-env draws its starts from its own
  Generator in the same order as the single env, so sub-env i follows the same trajectory as
  the single env reset with seed ``s + i`` (and reset without a seed after each episode).
* Same-step autoreset: when sub-env i ends at a step, the returned ``obs[i]`` is already the
  first observation of its next episode; ``info["final_obs"]`` (B, D) float32 holds the
  observation each env reached in this step *before* any reset (for envs that did not end it
  equals ``obs``), with the mask ``info["_final_obs"]`` (B,) of the envs that ended.
  ``info["final_info"]`` holds that step's info arrays before the reset, mask
  ``info["_final_info"]`` (when no env ended they are the arrays of ``info`` itself).
* The time limit (``max_episode_steps``, which ``make_vec`` passes from the registration) is
  the subclass's: truncated is True when an episode reaches it without terminating.
* ``info`` values are (B,) arrays, each with a ``_name`` mask (all True), as Gymnasium's
  vector envs lay out per-env info.

The sim is any object with ``num_envs``, ``config`` (with ``dt``, s), ``track``, ``obs``
(B, D) float32 (the current observations), ``poses`` (B, 3) ``[x, y, yaw]`` and
``reset_envs(envs (K,) int64, rngs)``, which starts new episodes for ``envs`` drawing from
``rngs[i]`` and writes only their rows of ``obs``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from mixgail.envs.vector_state import Snapshots, sub_env_generators

__all__ = ["SimVectorEnv"]


class SimVectorEnv(Snapshots, VectorEnv):
    """B sub-envs of one batch simulation (see the module docstring).

    Subclasses build their config and sim, then call ``super().__init__``, and implement
    :meth:`_step_sim`, :meth:`_info_arrays`, :meth:`_draw` and ``_buffers`` (the snapshot's
    state arrays, :class:`~mixgail.envs.vector_state.Snapshots`).

    Args:
        sim: the batch simulation (B = ``sim.num_envs``).
        max_episode_steps: the time limit per episode (None: none), as the subclass enforces it.
        render_mode: None or "rgb_array" (checked by the subclass).
        render_size: (H, W) of the rendered image.
        single_observation_space, single_action_space: one sub-env's spaces.
    """

    env_name: ClassVar[str] = ""
    """The env's short id (``RCCar-v0``), the prefix of its messages."""
    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 10,
                                          "autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, sim: Any, max_episode_steps: int | None, render_mode: str | None,
                 render_size: tuple[int, int], single_observation_space: spaces.Box,
                 single_action_space: spaces.Box):
        self.sim = sim
        self.config = sim.config
        self.track = sim.track
        self.num_envs = sim.num_envs
        self.max_episode_steps = max_episode_steps
        self.render_mode = render_mode
        self.render_size = tuple(render_size)
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.config.dt)}
        self.single_observation_space = single_observation_space
        self.single_action_space = single_action_space
        self.observation_space = batch_space(single_observation_space, self.num_envs)
        self.action_space = batch_space(single_action_space, self.num_envs)
        self._rngs: list[np.random.Generator] | None = None
        self._all = np.arange(self.num_envs, dtype=np.int64)
        self._ones = np.ones(self.num_envs, dtype=bool)
        self._trail: list[np.ndarray] = []

    # --------------------------------------------------------------- the subclass's part
    def _step_sim(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Check ``actions`` (B, A) and advance the sim one step; fresh (B,) arrays
        ``rewards`` float64, ``terminated`` bool and ``truncated`` bool."""
        raise NotImplementedError

    def _info_arrays(self) -> dict[str, np.ndarray]:
        """The info of the sim's current state: {name: fresh (B,) array}."""
        raise NotImplementedError

    def _draw(self) -> np.ndarray:
        """The rgb_array top view of every car (sub-env 0 highlighted, with ``self._trail``)."""
        raise NotImplementedError

    # ------------------------------------------------------------------ seeding
    def _seed(self, seed: int | Sequence[int | None] | None) -> None:
        self._rngs = sub_env_generators(self.num_envs, seed, self._rngs)

    @property
    def np_random_generators(self) -> list[np.random.Generator]:
        """The per-sub-env Generators (created by the first reset)."""
        if self._rngs is None:
            raise RuntimeError("call reset() first")
        return self._rngs

    # ---------------------------------------------------------------------- API
    def _info(self) -> dict[str, Any]:
        info: dict[str, Any] = self._info_arrays()
        for k in list(info):
            info[f"_{k}"] = self._ones.copy()
        return info

    def reset(self, *, seed: int | Sequence[int | None] | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every sub-env (``options`` is accepted and ignored, as by the single env)."""
        self._seed(seed)
        self.sim.reset_envs(self._all, self._rngs)
        self._trail = [self.sim.poses[0, :2].copy()]
        return self.sim.obs.copy(), self._info()

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                  np.ndarray, dict[str, Any]]:
        if self._rngs is None:
            raise RuntimeError(f"{type(self).__name__}: call reset() before step()")
        rewards, terminated, truncated = self._step_sim(actions)
        ended = terminated | truncated
        sim = self.sim
        final_obs = sim.obs.copy()  # the state reached in this step, before any reset
        if ended.any():
            final_info = self._info()
            sim.reset_envs(np.flatnonzero(ended), self._rngs)
            obs = sim.obs.copy()
            info = self._info()  # after the resets (fresh arrays: nothing aliases final_info)
        else:
            obs = final_obs.copy()
            info = self._info()
            # Nothing was reset, so the final info is this info: shared, not built twice.
            final_info = dict(info)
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
            gym.logger.warn(f"{self.env_name}: render() without a render_mode; pass "
                            "render_mode='rgb_array'")
            return None
        return self._draw()
