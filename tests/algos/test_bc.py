"""Behaviour cloning: the loss against hand-computed numbers, learning, normaliser, guards."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from mixgail.algos.bc import bc_loss, bc_pretrain, minibatches
from mixgail.data.demonstrations import Demonstrations, EpisodeInfo
from mixgail.errors import MixgailError
from mixgail.nets.policy import Policy


def linear_demos(n: int = 600, obs_dim: int = 3, episode_len: int = 100, seed: int = 0) -> Demonstrations:
    """States with an offset and scale, actions = clip(W s) in [-2, 2] (Pendulum's bounds)."""
    rng = np.random.default_rng(seed)
    obs = (rng.standard_normal((n, obs_dim)) * 3.0 + 5.0).astype(np.float32)
    weights = np.array([[0.4], [-0.3], [0.2]], dtype=np.float32)[:obs_dim]
    actions = np.clip((obs - 5.0) @ weights, -2.0, 2.0).astype(np.float32)
    next_obs = np.roll(obs, -1, axis=0)
    episode_id = np.arange(n) // episode_len
    truncated = np.zeros(n, bool)
    truncated[episode_len - 1 :: episode_len] = True
    next_obs[truncated] = rng.standard_normal((int(truncated.sum()), obs_dim)).astype(np.float32)
    episodes = tuple(
        EpisodeInfo(label="expert", episode_return=-100.0, length=episode_len, crashed=False, source="synthetic")
        for _ in range(n // episode_len)
    )
    return Demonstrations(
        obs=obs,
        actions=actions,
        next_obs=next_obs,
        rewards=np.zeros(n, np.float32),
        terminated=np.zeros(n, bool),
        truncated=truncated,
        episode_id=episode_id,
        episodes=episodes,
        env_id="Pendulum-v1",
        label="expert",
    )


def make_policy(obs_dim: int = 3, seed: int = 0) -> Policy:
    torch.manual_seed(seed)
    return Policy("Pendulum-v1", obs_dim, 1, [-2.0], [2.0], hidden=(32, 32))


def test_loss_matches_the_gaussian_nll_by_hand() -> None:
    policy = make_policy()
    # Make the mean exactly 0: zero the output layer of the mean network.
    head = policy.actor.mean_net[-1]
    torch.nn.init.zeros_(head.weight)
    torch.nn.init.zeros_(head.bias)
    with torch.no_grad():
        policy.actor.log_std.fill_(math.log(0.5))
    obs = torch.zeros(2, 3)
    actions = torch.tensor([[1.0], [-0.5]])
    loss, stats = bc_loss(policy, obs, actions, ent_coef=0.1)
    # NLL of N(0, 0.5^2): 0.5 * a^2 / 0.25 + log 0.5 + 0.5 * log(2 pi); a^2 = 1 and 0.25.
    half_log_2pi = 0.5 * math.log(2 * math.pi)
    nll = np.mean([2.0 * 1.0 + math.log(0.5) + half_log_2pi, 2.0 * 0.25 + math.log(0.5) + half_log_2pi])
    entropy = 0.5 + half_log_2pi + math.log(0.5)  # entropy of N(0, 0.5^2)
    assert stats["bc/nll"] == pytest.approx(nll, rel=1e-5)
    assert stats["bc/entropy"] == pytest.approx(entropy, rel=1e-5)
    assert float(loss.detach()) == pytest.approx(nll - 0.1 * entropy, rel=1e-5)
    assert stats["bc/mse"] == pytest.approx((1.0 + 0.25) / 2)


def test_bc_lowers_its_loss_and_fits_the_actions() -> None:
    demos = linear_demos()
    policy = make_policy()
    stats = bc_pretrain(policy, demos, epochs=40, batch_size=64, lr=3e-3, seed=0)
    assert stats["bc/grad_steps"] == 40 * 10
    assert stats["bc/loss"] < stats["bc/loss_start"] - 1.0
    predicted = policy.act(demos.obs[:200], deterministic=True)
    mse = float(np.mean((predicted - demos.actions[:200]) ** 2))
    assert mse < 0.05 * float(np.var(demos.actions))


def test_normaliser_is_fitted_on_the_demonstration_states() -> None:
    demos = linear_demos()
    policy = make_policy()
    bc_pretrain(policy, demos, epochs=0)
    np.testing.assert_allclose(policy.normalizer.mean.numpy(), demos.states.mean(axis=0), rtol=1e-5)
    np.testing.assert_allclose(policy.normalizer.var.numpy(), demos.states.var(axis=0), rtol=1e-4)


def test_log_std_floor_holds() -> None:
    demos = linear_demos()
    policy = make_policy()
    bc_pretrain(policy, demos, epochs=30, batch_size=64, lr=1e-2, min_log_std=-1.0)
    assert float(policy.actor.log_std.detach().min()) >= -1.0 - 1e-6


def test_same_seed_same_weights() -> None:
    demos = linear_demos()
    a, b = make_policy(seed=3), make_policy(seed=3)
    bc_pretrain(a, demos, epochs=2, seed=7)
    bc_pretrain(b, demos, epochs=2, seed=7)
    for x, y in zip(a.state_dict().values(), b.state_dict().values(), strict=True):
        torch.testing.assert_close(x, y)


def test_minibatches_cover_each_epoch_once() -> None:
    batches = minibatches(10, 4, torch.Generator().manual_seed(0))
    epoch = torch.cat([next(batches) for _ in range(3)])  # 4 + 4 + 2
    assert sorted(epoch.tolist()) == list(range(10))


def test_shape_mismatch_and_bad_arguments() -> None:
    demos = linear_demos(obs_dim=2)
    with pytest.raises(MixgailError, match="do not fit a policy"):
        bc_pretrain(make_policy(obs_dim=3), demos, epochs=1)
    with pytest.raises(MixgailError, match="epochs"):
        bc_pretrain(make_policy(obs_dim=2), demos, epochs=-1)
    with pytest.raises(MixgailError, match="learning rate"):
        bc_pretrain(make_policy(obs_dim=2), demos, epochs=1, lr=0.0)
