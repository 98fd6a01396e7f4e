import gymnasium as gym
import numpy as np
import pytest
import torch

from mixgail.algos.advantage import discounted_returns
from mixgail.data.rollout import RolloutState, collect_rollout
from mixgail.envs.make import make_vec_env
from mixgail.errors import MixgailError
from mixgail.nets.policy import Policy


class CounterVectorEnv(gym.vector.VectorEnv):
    """Two envs; obs = [episode number, step in episode]. Env 0 terminates after 3 steps,
    env 1 is truncated after 2. Same-step autoreset with a dense final_obs, like the
    native mixgail batched envs. Reward = 100 * episode number + step (so a leak shows)."""

    metadata = {"autoreset_mode": gym.vector.AutoresetMode.SAME_STEP}

    def __init__(self):
        self.num_envs = 2
        self.single_observation_space = gym.spaces.Box(-np.inf, np.inf, (2,), np.float32)
        self.single_action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, 2)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, 2)
        self.lengths = np.array([3, 2])
        self.actions_seen = []

    def reset(self, *, seed=None, options=None):
        self.episode = np.zeros(2)
        self.t = np.zeros(2)
        return self._obs(), {}

    def _obs(self):
        return np.stack([self.episode, self.t], axis=1).astype(np.float32)

    def step(self, actions):
        self.actions_seen.append(np.array(actions))
        self.t += 1
        rewards = 100 * self.episode + self.t
        ended = self.t >= self.lengths
        terminated = ended & np.array([True, False])
        truncated = ended & np.array([False, True])
        info = {}
        if ended.any():
            info["final_obs"] = self._obs()
            info["_final_obs"] = ended.copy()
            info["final_info"] = {"progress": self.t / 10.0, "_progress": ended.copy()}
            info["_final_info"] = ended.copy()
            self.episode[ended] += 1
            self.t[ended] = 0
        return self._obs(), rewards, terminated, truncated, info


def constant_driver(obs):
    return np.full((obs.shape[0], 1), 5.0, np.float32)  # out of bounds: must be clipped


def test_same_step_autoreset_uses_the_final_obs_and_nothing_leaks():
    env = CounterVectorEnv()
    state = RolloutState.start(env)
    batch = collect_rollout(env, None, 6, state, driver=constant_driver)
    # env 0: episodes of 3 steps. At t = 2 the episode ends: next_obs is its final obs
    # [0, 3], while obs[3] is already the next episode's first obs [1, 0].
    np.testing.assert_array_equal(batch.next_obs[2, 0], [0, 3])
    np.testing.assert_array_equal(batch.obs[3, 0], [1, 0])
    np.testing.assert_array_equal(batch.terminated[:, 0], [0, 0, 1, 0, 0, 1])
    np.testing.assert_array_equal(batch.truncated[:, 1], [0, 1, 0, 1, 0, 1])
    # elsewhere next_obs[t] == obs[t + 1]
    not_ended = ~batch.ended[:-1]
    np.testing.assert_array_equal(batch.next_obs[:-1][not_ended], batch.obs[1:][not_ended])
    # reward-to-go inside the first episode of env 0 does not see episode 2's rewards (>= 100)
    to_go = discounted_returns(batch.rewards["env"], batch.terminated, batch.truncated, 1.0)
    np.testing.assert_allclose(to_go[:3, 0], [6, 5, 3])
    # finished episodes, in order, with their final-step info
    np.testing.assert_array_equal(batch.episode_lengths, [2, 3, 2, 3, 2])
    np.testing.assert_array_equal(batch.episode_env_index, [1, 0, 1, 0, 1])
    np.testing.assert_allclose(batch.episode_returns, [3, 6, 203, 306, 403])
    np.testing.assert_allclose(batch.episode_info["progress"], [0.2, 0.3, 0.2, 0.3, 0.2])
    # driver actions: clipped for the env, NaN log-probs (not a policy sample)
    assert np.all(np.concatenate(env.actions_seen) == 1.0)
    assert np.all(batch.env_actions == 1.0) and np.isnan(batch.log_probs).all()


def test_episode_stats_carry_over_between_calls():
    env = CounterVectorEnv()
    state = RolloutState.start(env)
    first = collect_rollout(env, None, 2, state, driver=constant_driver)
    second = collect_rollout(env, None, 2, state, driver=constant_driver)
    # env 0's first episode spans both calls: steps 1, 2 in the first, 3 in the second
    assert first.episode_env_index.tolist() == [1]
    assert second.episode_env_index.tolist() == [0, 1]
    assert second.episode_lengths.tolist() == [3, 2]
    assert second.episode_returns.tolist() == [6, 203]
    assert state.env_steps == 8


def test_policy_rollout_on_gymnasium_sync_env_with_object_final_obs():
    env = make_vec_env("Pendulum-v1", 3, max_episode_steps=5)
    policy = Policy.for_env("Pendulum-v1", env.single_observation_space, env.single_action_space)
    state = RolloutState.start(env, seed=0)
    batch = collect_rollout(env, policy, 7, state)
    assert batch.obs.shape == (7, 3, 3) and batch.actions.shape == (7, 3, 1)
    assert batch.truncated[4].all() and not batch.truncated[[0, 1, 2, 3, 5, 6]].any()
    # Pendulum's obs is (cos, sin, omega): the final obs differs from the reset obs
    assert not np.allclose(batch.next_obs[4], batch.obs[5])
    np.testing.assert_allclose(batch.next_obs[:4], batch.obs[1:5])
    # the log-probs are those of the unclipped actor-space samples
    with torch.no_grad():
        # the normaliser was still the identity while sampling (it updates after the rollout)
        lp = policy.actor.log_prob(torch.from_numpy(batch.obs[0]), torch.from_numpy(batch.actions[0]))
    np.testing.assert_allclose(batch.log_probs[0], lp.numpy(), rtol=1e-5)
    np.testing.assert_allclose(batch.env_actions, np.clip(2.0 * batch.actions, -2, 2), rtol=1e-6)
    # the normaliser was updated once, with all T * B observations
    assert policy.normalizer.count.item() == 21
    assert batch.episode_lengths.tolist() == [5, 5, 5]
    env.close()


def test_frozen_normaliser_is_not_updated_and_state_shape_checked():
    env = make_vec_env("Pendulum-v1", 2)
    policy = Policy.for_env("Pendulum-v1", env.single_observation_space, env.single_action_space)
    policy.normalizer.frozen = True
    state = RolloutState.start(env, seed=1)
    collect_rollout(env, policy, 3, state)
    assert policy.normalizer.count.item() == 0
    state.obs = np.zeros((5, 3), np.float32)
    with pytest.raises(MixgailError, match="rollout state"):
        collect_rollout(env, policy, 3, state)
    env.close()


def test_seeded_rollouts_are_reproducible():
    def run():
        torch.manual_seed(123)
        env = make_vec_env("Pendulum-v1", 2)
        policy = Policy.for_env("Pendulum-v1", env.single_observation_space, env.single_action_space)
        state = RolloutState.start(env, seed=7)
        return collect_rollout(env, policy, 10, state)

    a, b = run(), run()
    np.testing.assert_array_equal(a.obs, b.obs)
    np.testing.assert_array_equal(a.actions, b.actions)
