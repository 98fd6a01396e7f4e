"""Native batched ``mixgail/Racing-v0``: B cars in one :class:`~mixgail.envs.racing.RacingSim`.

``gymnasium.make_vec("mixgail/Racing-v0", num_envs=B, vectorization_mode="vector_entry_point")``
returns :class:`RacingVectorEnv`, a :class:`~mixgail.envs.sim_vector.SimVectorEnv`: B single
``RacingEnv``s under Gymnasium's ``SyncVectorEnv`` with same-step autoreset, only faster (the
seeding, autoreset and info contract are in that module). ``info["final_obs"]`` is (B, 29)
float32. The time limit (``max_episode_steps``) is enforced inside the simulation's kernel.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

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
from mixgail.envs.sim_vector import SimVectorEnv
from mixgail.errors import MixgailError

__all__ = ["RacingVectorEnv"]


class RacingVectorEnv(SimVectorEnv):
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

    env_name = "Racing-v0"
    metadata: ClassVar[dict[str, Any]] = {**SimVectorEnv.metadata, "render_fps": 20}

    def __init__(self, num_envs: int, max_episode_steps: int | None = None,
                 render_mode: str | None = None, render_size: tuple[int, int] = (480, 480),
                 render_view: str = "track", **config: Any):
        check_render_args(render_mode, render_view, self.metadata["render_modes"])
        try:
            cfg = RacingConfig(**config)
        except TypeError as exc:
            raise MixgailError(f"Racing-v0: {exc}") from None
        self.render_view = render_view
        super().__init__(
            RacingSim(num_envs, cfg, max_episode_steps=max_episode_steps), max_episode_steps,
            render_mode, (int(render_size[0]), int(render_size[1])),
            observation_space(), action_space(),
        )

    def _buffers(self) -> dict[str, np.ndarray]:
        sim = self.sim
        return {"state": sim.state, "fc": sim._fc, "ic": sim._ic, "obs": sim.obs, "rewards": sim.rewards,
                "terminated": sim.terminated, "truncated": sim.truncated, "end": sim.end}

    def _step_sim(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        sim = self.sim
        sim.step(check_actions(actions, (self.num_envs, ACT_DIM)))
        return sim.rewards.copy(), sim.terminated.copy(), sim.truncated.copy()

    def _info_arrays(self) -> dict[str, np.ndarray]:
        return self.sim.info()

    def _draw(self) -> np.ndarray:
        return draw(self.sim, slice(0, self.num_envs), self._trail, self.render_size,
                    self.render_view)
