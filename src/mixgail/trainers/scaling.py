"""Scaled performance: an evaluation return as a fraction of the expert's (1.0 = expert).

Paper (Section VI): evaluation return divided by the expert data's mean return. That ratio
only means something when returns cannot be negative; for envs whose returns can be
(Pendulum-v1, ...) the score is normalised against a uniformly random policy instead,

    (R - R_random) / (R_expert - R_random),

and the random policy's return is measured once per run and recorded in config.json.

The built-in envs' true rewards are progress measures: RCCar-v0's sums to the fraction of the
circuit covered (0..1), Racing-v0's TORCS-style progress is positive for any car that moves
forward, and a random policy scores near 0 on both, so they use the paper's plain ratio.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from mixgail.data.demonstrations import Demonstrations
from mixgail.errors import MixgailError

RATIO_ENVS = ("mixgail/RCCar-v0", "mixgail/Racing-v0", "mixgail/Torcs-v0")


@dataclass(frozen=True)
class PerformanceScale:
    """``mode`` is "ratio" (R / R_expert) or "random-normalised"."""

    mode: str
    expert_return: float
    random_return: float = 0.0

    def __call__(self, ret: float) -> float:
        if self.mode == "ratio":
            return ret / self.expert_return
        return (ret - self.random_return) / (self.expert_return - self.random_return)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def for_run(
        cls, env_id: str, expert: Demonstrations, env_kwargs: dict[str, Any] | None = None,
        seed: int = 0, episodes: int = 10,
    ) -> PerformanceScale:
        expert_return = float(expert.mean_return)  # finite: a dataset holds >= 1 episode
        if env_id in RATIO_ENVS:
            if expert_return <= 0:
                raise MixgailError(f"the expert dataset's mean return is {expert_return:.4g}; it must be > 0")
            return cls("ratio", expert_return)
        random_return = random_policy_return(env_id, env_kwargs or {}, seed=seed, episodes=episodes)
        if expert_return <= random_return:
            raise MixgailError(
                f"the expert's mean return {expert_return:.4g} is not above a random policy's "
                f"{random_return:.4g}; scaled performance would be meaningless"
            )
        return cls("random-normalised", expert_return, random_return)


def random_policy_return(env_id: str, env_kwargs: dict[str, Any], seed: int, episodes: int) -> float:
    """Mean true return of a uniformly random policy over ``episodes`` complete episodes."""
    from mixgail.data.rollout import RolloutState, collect_rollout
    from mixgail.envs.make import make_vec_env

    env = make_vec_env(env_id, min(episodes, 8), **env_kwargs)
    rng = np.random.default_rng(seed)
    low, high = env.single_action_space.low, env.single_action_space.high

    def driver(obs: np.ndarray) -> np.ndarray:
        return rng.uniform(low, high, size=(len(obs), len(low))).astype(np.float32)

    try:
        state = RolloutState.start(env, seed=seed + 200_000)
        returns: list[float] = []
        for _ in range(10_000):
            batch = collect_rollout(env, None, 64, state, driver=driver)
            returns.extend(batch.episode_returns.tolist())
            if len(returns) >= episodes:
                break
    finally:
        env.close()
    if not returns:
        raise MixgailError(f"{env_id}: a random policy finished no episode; cannot normalise returns")
    return float(np.mean(returns[:episodes]))
