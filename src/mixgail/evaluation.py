"""Evaluation of a policy on the true reward: deterministic actions, frozen normaliser, a
separate env instance. Never used for training.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mixgail.data.rollout import RolloutState, collect_rollout
from mixgail.envs.make import make_vec_env
from mixgail.errors import MixgailError
from mixgail.nets.policy import Policy


def evaluate(
    env_id: str,
    policy: Policy,
    episodes: int,
    seed: int,
    env_kwargs: dict[str, Any] | None = None,
    num_envs: int | None = None,
    max_steps: int = 1_000_000,
) -> dict[str, Any]:
    """Run ``episodes`` episodes with the policy's mean action and report true-reward stats.

    Sub-env i of ``num_envs`` (default ``min(episodes, 16)``) is seeded ``seed + i`` and runs
    a fixed quota of episodes (``episodes`` split as evenly as possible), so the result does
    not favour short episodes. The policy's normaliser is not updated.

    Returns:
        ``return_mean``, ``return_std``, ``length_mean``, ``episodes``, ``returns`` (list),
        ``lengths`` (list) and, for every numeric key the env reports in its final-step info
        (e.g. ``progress``, ``crashed``), ``<key>_mean``; ``crash_rate`` when ``crashed`` is
        reported.
    """
    if episodes < 1:
        raise MixgailError(f"evaluation needs episodes >= 1, got {episodes}")
    num_envs = int(num_envs or min(episodes, 16))
    env = make_vec_env(env_id, num_envs, **(env_kwargs or {}))
    quota = np.full(num_envs, episodes // num_envs)
    quota[: episodes % num_envs] += 1
    done = np.zeros(num_envs, np.int64)
    returns: list[float] = []
    lengths: list[int] = []
    infos: dict[str, list[float]] = {}
    try:
        state = RolloutState.start(env, seed=seed)

        def driver(obs: np.ndarray) -> np.ndarray:
            return policy.act(obs, deterministic=True)

        steps = 0
        while (done < quota).any():
            if steps >= max_steps:
                raise MixgailError(f"evaluation did not finish {episodes} episodes in {max_steps} steps")
            batch = collect_rollout(env, policy, 64, state, driver=driver, update_normalizer=False)
            steps += batch.size
            for e, env_index in enumerate(batch.episode_env_index):
                if done[env_index] >= quota[env_index]:
                    continue
                done[env_index] += 1
                returns.append(float(batch.episode_returns[e]))
                lengths.append(int(batch.episode_lengths[e]))
                for key, values in batch.episode_info.items():
                    infos.setdefault(key, []).append(float(values[e]))
    finally:
        env.close()

    result: dict[str, Any] = {
        "return_mean": float(np.mean(returns)),
        "return_std": float(np.std(returns)),
        "length_mean": float(np.mean(lengths)),
        "episodes": len(returns),
        "returns": returns,
        "lengths": lengths,
    }
    for key, values in infos.items():
        result[f"{key}_mean"] = float(np.nanmean(values)) if len(values) else float("nan")
    if "crashed" in infos:
        result["crash_rate"] = result["crashed_mean"]
    return result
