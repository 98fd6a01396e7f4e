"""The pure parts of rollout workers: how sub-envs split, how batches join, how seeds derive,
and one worker in this process against the learner's own rollout."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from mixgail.data.buffer import RolloutBatch, concatenate_envs
from mixgail.data.rollout import RolloutState, collect_rollout
from mixgail.data.workers import RolloutWorker, WorkerSpec, sampling_seed, split_envs
from mixgail.envs.make import make_vec_env
from mixgail.errors import MixgailError
from mixgail.nets.policy import Policy


def test_envs_split_contiguously_and_as_evenly_as_numpy():
    assert split_envs(16, 2) == [(0, 8), (8, 8)]
    assert split_envs(7, 3) == [(0, 3), (3, 2), (5, 2)]  # np.array_split's sizes
    assert [len(a) for a in np.array_split(np.arange(7), 3)] == [3, 2, 2]
    assert split_envs(4, 4) == [(0, 1), (1, 1), (2, 1), (3, 1)]
    with pytest.raises(MixgailError, match="rollout-workers 5 exceeds num-envs 4"):
        split_envs(4, 5)
    with pytest.raises(MixgailError, match="rollout-workers must be >= 1"):
        split_envs(4, 0)


def test_worker_zero_samples_like_the_learner_and_the_others_independently():
    assert sampling_seed(3, 0) == 3
    seeds = {sampling_seed(3, w) for w in range(1, 64)}
    assert len(seeds) == 63 and not seeds & {3, 4, 5}  # not the discriminator's / critics' seed + 1, + 2
    assert sampling_seed(3, 1) == sampling_seed(3, 1) != sampling_seed(4, 1)  # a function of (seed, w)
    assert all(0 <= s < 2**63 for s in seeds)


def _batch(t: int, b: int, first: int, episodes: list[tuple[int, float]], info: dict | None = None) -> RolloutBatch:
    """A batch whose obs hold (column + first) so that the joined order shows."""
    obs = np.tile((np.arange(b) + first).astype(np.float32)[None, :, None], (t, 1, 2))
    return RolloutBatch(
        obs=obs, actions=obs[..., :1].copy(), env_actions=obs[..., :1].copy(), log_probs=obs[..., 0].copy(),
        rewards={"env": obs[..., 0].copy()}, terminated=np.zeros((t, b), bool), truncated=np.zeros((t, b), bool),
        next_obs=obs + 1, episode_returns=np.array([r for _, r in episodes], np.float64),
        episode_lengths=np.ones(len(episodes), np.int64), episode_env_index=np.array([e for e, _ in episodes], np.int64),
        episode_info=info or {},
    )


def test_batches_join_side_by_side_in_worker_order():
    a = _batch(3, 2, 0, [(1, 10.0)], {"progress": np.array([0.5])})
    b = _batch(3, 3, 2, [(0, 20.0), (2, 30.0)])
    joined = concatenate_envs([a, b])
    assert joined.obs.shape == (3, 5, 2) and joined.num_envs == 5
    np.testing.assert_array_equal(joined.obs[0, :, 0], [0, 1, 2, 3, 4])  # worker 0's columns first
    np.testing.assert_array_equal(joined.flat().obs[:5, 0], [0, 1, 2, 3, 4])  # row t * B + b
    # Episodes: worker 0's, then worker 1's, their env index shifted by worker 0's 2 columns.
    np.testing.assert_array_equal(joined.episode_returns, [10.0, 20.0, 30.0])
    np.testing.assert_array_equal(joined.episode_env_index, [1, 2, 4])
    np.testing.assert_array_equal(joined.episode_info["progress"], [0.5, np.nan, np.nan])
    assert not np.shares_memory(joined.obs, a.obs)
    with pytest.raises(MixgailError, match="different lengths"):
        concatenate_envs([a, _batch(4, 2, 0, [])])


def test_a_worker_steps_the_learners_sub_envs():
    """Worker 1 of 2 (sub-envs 2 and 3 of 4) steps the learner's columns 2 and 3, step for step:
    its env streams are the run's (reset seed s + 2, s + 3)."""
    env = make_vec_env("mixgail/RCCar-v0", 4)
    policy = Policy.for_env("mixgail/RCCar-v0", env.single_observation_space, env.single_action_space)
    # Actions exactly 0 whatever the batch and the generator (a zero output layer, std exp(-200)
    # = 0 in float32): the env streams alone decide the batch. (Equal weights on other batch
    # sizes need not give equal bits: a matrix product's rounding depends on the batch size.)
    with torch.no_grad():
        out_layer = [m for m in policy.actor.mean_net.modules() if isinstance(m, torch.nn.Linear)][-1]
        out_layer.weight.zero_()
        out_layer.bias.zero_()
        policy.actor.log_std.fill_(-200.0)
    full = collect_rollout(env, policy, 120, RolloutState.start(env, seed=5), update_normalizer=False)
    worker = RolloutWorker(WorkerSpec(index=1, env="mixgail/RCCar-v0", num_envs=2, first_env=2, seed=5))
    worker.start()
    worker.set_policy(policy.config())
    part, seconds = worker.collect(policy.state_dict(), 120)
    worker.close()
    np.testing.assert_array_equal(part.obs, full.obs[:, 2:])
    np.testing.assert_array_equal(part.terminated, full.terminated[:, 2:])
    np.testing.assert_array_equal(part.next_obs, full.next_obs[:, 2:])
    assert full.ended[:, 2:].any() and seconds > 0  # episodes ended (and restarted) on the way
