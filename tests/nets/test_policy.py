import gymnasium as gym
import numpy as np
import pytest
import torch

from mixgail.errors import MixgailError
from mixgail.nets.policy import ActionScaler, Policy


def make_policy(env_id="Pendulum-v1"):
    obs_space = gym.spaces.Box(-np.inf, np.inf, (3,), np.float32)
    act_space = gym.spaces.Box(np.array([-2.0, 0.0], np.float32), np.array([2.0, 1.0], np.float32))
    return Policy.for_env(env_id, obs_space, act_space, hidden=(16, 16))


def test_action_scaler_maps_bounds_and_clips():
    scaler = ActionScaler(np.array([-2.0, 0.0]), np.array([2.0, 1.0]))
    np.testing.assert_allclose(scaler.to_env(np.array([[-1.0, -1.0], [1.0, 1.0], [0.0, 0.0]])),
                               [[-2.0, 0.0], [2.0, 1.0], [0.0, 0.5]])
    np.testing.assert_allclose(scaler.to_env(np.array([[5.0, -5.0]])), [[2.0, 0.0]])
    a = np.array([[0.3, -0.7]], np.float32)
    np.testing.assert_allclose(scaler.to_actor(scaler.to_env(a)), a, atol=1e-6)
    unbounded = ActionScaler(np.array([-np.inf]), np.array([np.inf]))
    np.testing.assert_allclose(unbounded.to_env(np.array([[7.0]])), [[7.0]])


def test_sample_log_probs_match_actor_and_act_respects_bounds():
    torch.manual_seed(0)
    policy = make_policy()
    obs = np.random.default_rng(0).normal(size=(32, 3)).astype(np.float32)
    policy.normalizer.update(obs)
    actions, log_probs = policy.sample(obs, torch.Generator().manual_seed(1))
    with torch.no_grad():
        expected = policy.actor.log_prob(policy.normalizer(torch.from_numpy(obs)), torch.from_numpy(actions))
    np.testing.assert_allclose(log_probs, expected.numpy(), rtol=1e-5, atol=1e-5)
    env_actions = policy.act(obs)
    assert env_actions.shape == (32, 2)
    assert (env_actions >= [-2.0, 0.0]).all() and (env_actions <= [2.0, 1.0]).all()
    with pytest.raises(MixgailError, match="do not fit"):
        policy.act(np.zeros((2, 4), np.float32))


def test_sample_is_the_written_out_gaussian_bit_for_bit():
    """sample = sample_with_noise + log_probs_of_noise, and both are the Gaussian written out
    (normalise, mean net, one randn, mean + exp(log_std) * noise): the same bits as before the
    rollout path split them, so runs resume across that change identically."""
    policy = make_policy()
    rng = np.random.default_rng(2)
    policy.normalizer.update(rng.normal(size=(40, 3)))
    with torch.no_grad():
        policy.actor.log_std.copy_(torch.tensor([-0.3, 0.2]))
    obs = rng.normal(size=(8, 3)).astype(np.float32)
    actions, log_probs = policy.sample(obs, torch.Generator().manual_seed(4))
    with torch.inference_mode():
        x = torch.from_numpy(obs)
        mean_n = policy.normalizer.mean.to(torch.float32)
        std_n = torch.sqrt(policy.normalizer.var + policy.normalizer.eps).to(torch.float32)
        mean = policy.actor.mean_net(torch.clamp((x - mean_n) / std_n, -policy.normalizer.clip, policy.normalizer.clip))
        noise = torch.randn(mean.shape, generator=torch.Generator().manual_seed(4), dtype=mean.dtype)
        expected = mean + policy.actor.log_std.exp() * noise
        expected_lp = (-0.5 * noise.square() - policy.actor.log_std - 0.5 * float(np.log(2.0 * np.pi))).sum(dim=-1)
    assert np.array_equal(actions, expected.numpy()) and np.array_equal(log_probs, expected_lp.numpy())
    steps = np.stack([policy.sample_with_noise(obs, torch.Generator().manual_seed(s))[1] for s in range(5)])
    per_step = np.stack([policy.log_probs_of_noise(n) for n in steps])
    assert np.array_equal(policy.log_probs_of_noise(steps), per_step)


def test_save_load_round_trip(tmp_path):
    policy = make_policy()
    obs = np.random.default_rng(1).normal(size=(10, 3)).astype(np.float32)
    policy.normalizer.update(obs * 5 + 2)
    path = tmp_path / "policy.pt"
    policy.save(path, metadata={"env_steps": 123})
    loaded = Policy.load(path, env_id="Pendulum-v1")
    np.testing.assert_array_equal(loaded.act(obs, deterministic=True), policy.act(obs, deterministic=True))
    assert loaded.normalizer.count.item() == 10
    assert loaded.metadata["env_steps"] == 123
    assert loaded.config() == policy.config()


def test_load_rejects_a_checkpoint_from_another_env(tmp_path):
    path = tmp_path / "policy.pt"
    make_policy("mixgail/RCCar-v0").save(path)
    assert Policy.load(path, env_id="RCCar-v0").env_id == "mixgail/RCCar-v0"  # same env, short id
    with pytest.raises(MixgailError, match="is a policy for mixgail/RCCar-v0, not for Pendulum-v1"):
        Policy.load(path, env_id="Pendulum-v1")
    with pytest.raises(MixgailError, match="observation"):
        Policy.load(path, observation_space=gym.spaces.Box(-1, 1, (5,)))
    with pytest.raises(MixgailError, match="action"):
        Policy.load(path, action_space=gym.spaces.Box(-1, 1, (1,)))


def test_non_box_action_space_is_rejected():
    with pytest.raises(MixgailError, match="Box"):
        Policy.for_env("x", gym.spaces.Box(-1, 1, (3,)), gym.spaces.Discrete(3))
