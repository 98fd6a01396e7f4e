"""Native batched ``mixgail/RCCar-v0``: B cars in one :class:`~mixgail.envs.rccar.RCCarSim`.

``gymnasium.make_vec("mixgail/RCCar-v0", num_envs=B, vectorization_mode="vector_entry_point")``
returns :class:`RCCarVectorEnv`, a :class:`~mixgail.envs.sim_vector.SimVectorEnv`: B single
``RCCarEnv``s under Gymnasium's ``SyncVectorEnv`` with same-step autoreset, only faster (the
seeding, autoreset and info contract are in that module). ``info["final_obs"]`` is (B, D)
float32 with D = ``num_rays``. The time limit (``max_episode_steps``) is enforced here, on
the sim's step counter.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces

from mixgail.envs.rccar import RCCarConfig, RCCarSim, check_actions
from mixgail.envs.render import render_top_view
from mixgail.envs.sim_vector import SimVectorEnv
from mixgail.errors import MixgailError

__all__ = ["RCCarVectorEnv"]


class RCCarVectorEnv(SimVectorEnv):
    """B ``mixgail/RCCar-v0`` cars stepped together (see the module docstring).

    Args:
        num_envs: B, the number of sub-envs.
        max_episode_steps: time limit per episode (None: none).
        render_mode: None or "rgb_array" (one top view with every car; the first is red).
        render_size: (H, W) of the rendered image.
        **config: the fields of :class:`~mixgail.envs.rccar.RCCarConfig`, as for the single
            env. Every sub-env drives the same track.
    """

    env_name = "RCCar-v0"
    metadata: ClassVar[dict[str, Any]] = {**SimVectorEnv.metadata, "render_fps": 10}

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
            cfg = RCCarConfig(**config)
        except TypeError as exc:
            raise MixgailError(f"RCCar-v0: {exc}") from None
        n = cfg.num_rays
        super().__init__(
            RCCarSim(num_envs, cfg),
            None if max_episode_steps is None else int(max_episode_steps),
            render_mode, render_size,
            spaces.Box(0.0, 1.0, shape=(n,), dtype=np.float32),
            spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32),
        )

    def _buffers(self) -> dict[str, np.ndarray]:
        sim = self.sim
        return {"f": sim._f, "n": sim._n, "b": sim._b, "obs": sim.obs}

    def _step_sim(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        sim = self.sim
        rewards, terminated = sim.step(check_actions(actions, (self.num_envs, 1))[:, 0])
        terminated = terminated.copy()
        if self.max_episode_steps is not None:
            truncated = (sim.elapsed >= self.max_episode_steps) & ~terminated
        else:
            truncated = np.zeros(self.num_envs, dtype=bool)
        return rewards.copy(), terminated, truncated

    def _info_arrays(self) -> dict[str, np.ndarray]:
        sim = self.sim
        return {"wall_index": sim.wall.copy(), "progress": sim.progress.copy(),
                "collision": sim.collision.copy()}

    def _draw(self) -> np.ndarray:
        return render_top_view(self.track, self.sim.poses, rays=self.sim.ray_ends(slice(0, 1)),
                               size=self.render_size, trail=np.asarray(self._trail))
