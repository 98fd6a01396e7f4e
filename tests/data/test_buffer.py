import math

import numpy as np
import pytest

from mixgail.data.buffer import RolloutBatch
from mixgail.errors import MixgailError


def make_batch(t=3, b=2):
    n = t * b
    return RolloutBatch(
        obs=np.arange(n * 2, dtype=np.float32).reshape(t, b, 2),
        actions=np.zeros((t, b, 1), np.float32),
        env_actions=np.zeros((t, b, 1), np.float32),
        log_probs=np.zeros((t, b), np.float32),
        rewards={"env": np.arange(n, dtype=np.float32).reshape(t, b)},
        terminated=np.zeros((t, b), bool),
        truncated=np.zeros((t, b), bool),
        next_obs=np.zeros((t, b, 2), np.float32),
    )


def test_flat_rows_are_time_major():
    batch = make_batch()
    flat = batch.flat()
    assert flat.obs.shape == (6, 2) and flat.rewards["env"].shape == (6,)
    # row t * B + b is step t of env b
    np.testing.assert_array_equal(flat.obs[1 * 2 + 1], batch.obs[1, 1])
    assert flat.rewards["env"][5] == batch.rewards["env"][2, 1]
    assert np.shares_memory(flat.obs, batch.obs)  # views, not copies


def test_add_reward_checks_shape():
    batch = make_batch()
    batch.add_reward("gail", np.ones(6))
    assert batch.rewards["gail"].shape == (3, 2)
    with pytest.raises(MixgailError, match="gail"):
        batch.add_reward("gail", np.ones((2, 3, 1)))


def test_episode_stats_nan_when_no_episode_finished():
    batch = make_batch()
    stats = batch.episode_stats()
    assert math.isnan(stats["rollout/ep_return"]) and stats["rollout/episodes"] == 0.0
    batch.episode_returns = np.array([1.0, 3.0])
    batch.episode_lengths = np.array([4, 6])
    batch.episode_info = {"crashed": np.array([1.0, 0.0])}
    stats = batch.episode_stats()
    assert stats["rollout/ep_return"] == 2.0 and stats["rollout/ep_length"] == 5.0
    assert stats["rollout/ep_crashed"] == 0.5
