import numpy as np
import pytest
import torch
from torch.nn.utils import parameters_to_vector

from mixgail.algos import trpo
from mixgail.algos.configs import TRPOConfig
from mixgail.algos.trpo import conjugate_gradient, trpo_step
from mixgail.nets.actor import GaussianActor


def test_conjugate_gradient_solves_an_spd_system():
    g = torch.Generator().manual_seed(0)
    m = torch.randn(6, 6, generator=g, dtype=torch.float64)
    a = m @ m.T + 0.5 * torch.eye(6, dtype=torch.float64)
    b = torch.randn(6, generator=g, dtype=torch.float64)
    x = conjugate_gradient(lambda v: a @ v, b, iters=20)
    torch.testing.assert_close(x, torch.linalg.solve(a, b), rtol=1e-6, atol=1e-8)


def make_problem(seed=0, n=512):
    torch.manual_seed(seed)
    actor = GaussianActor(4, 2, hidden=(32, 32))
    obs = torch.randn(n, 4)
    with torch.no_grad():
        actions = actor(obs).sample()
        old_log_prob = actor.log_prob(obs, actions)
    # advantages that favour actions near a state-dependent target: a learnable signal
    advantages = -((actions - torch.tanh(obs[:, :2])) ** 2).sum(-1)
    return actor, obs, actions, advantages, old_log_prob


def exact_kl(actor, obs, old_mean, old_log_std):
    with torch.no_grad():
        new = actor(obs)
        old = torch.distributions.Normal(old_mean, old_log_std.exp().expand_as(old_mean))
        return float(torch.distributions.kl_divergence(old, new).sum(-1).mean())


def test_accepted_step_respects_the_kl_bound_and_improves():
    actor, obs, actions, adv, old_lp = make_problem()
    with torch.no_grad():
        old_mean, old_log_std = actor.mean_net(obs).clone(), actor.log_std.clone()
    config = TRPOConfig(max_kl=0.01)
    stats = trpo_step(actor, obs, actions, adv, old_lp, config)
    assert stats["policy/accepted"] == 1.0
    kl = exact_kl(actor, obs, old_mean, old_log_std)
    assert 0.0 < kl <= config.max_kl
    assert stats["policy/kl"] == pytest.approx(kl, rel=1e-4)
    assert stats["policy/surrogate_gain"] > 0.0
    assert stats["policy/step_norm"] > 0.0
    assert set(stats) >= {"policy/kl", "policy/surrogate_gain", "policy/backtracks",
                          "policy/accepted", "policy/entropy", "policy/step_norm"}


def test_several_steps_keep_improving_the_objective():
    actor, obs, actions, adv, old_lp = make_problem(seed=1)
    for _ in range(3):
        stats = trpo_step(actor, obs, actions, adv, old_lp, TRPOConfig(max_kl=0.02))
        assert stats["policy/accepted"] == 1.0


def test_failed_line_search_restores_the_parameters(monkeypatch):
    actor, obs, actions, adv, old_lp = make_problem()
    before = parameters_to_vector(actor.parameters()).clone()
    # Force every trial to fail (as a KL blow-up would): the search must revert.
    monkeypatch.setattr(trpo, "_accept", lambda gain, kl, max_kl: False)
    stats = trpo_step(actor, obs, actions, adv, old_lp, TRPOConfig(backtrack_iters=5))
    assert stats["policy/accepted"] == 0.0
    assert stats["policy/backtracks"] == 5.0
    assert stats["policy/kl"] == 0.0 and stats["policy/step_norm"] == 0.0
    torch.testing.assert_close(parameters_to_vector(actor.parameters()), before, rtol=0, atol=0)


def test_a_tiny_trust_region_with_no_backtracking_budget_is_reverted():
    actor, obs, actions, adv, old_lp = make_problem()
    before = parameters_to_vector(actor.parameters()).clone()
    stats = trpo_step(actor, obs, actions, adv, old_lp, TRPOConfig(backtrack_iters=0))
    assert stats["policy/accepted"] == 0.0
    assert torch.equal(parameters_to_vector(actor.parameters()), before)


def test_entropy_bonus_raises_the_log_std():
    actor, obs, actions, _, old_lp = make_problem()
    zero_adv = torch.zeros(len(obs))
    start = actor.log_std.detach().clone()
    stats = trpo_step(actor, obs, actions, zero_adv, old_lp,
                      TRPOConfig(entropy_coef=1.0, normalize_advantages=False))
    assert stats["policy/accepted"] == 1.0
    assert (actor.log_std.detach() > start).all()


@pytest.mark.parametrize("fisher_fraction", [0.25, 1 / 256])
def test_subsampled_fisher_still_respects_the_bound(fisher_fraction):
    """The Fisher products see only every k-th state, but the line search measures the KL on
    the whole batch, so an accepted step keeps it within max_kl. At 1/256 the Fisher rests on
    4 of 1,024 states and the full step overshoots: the bound holds only because the search
    shrinks it."""
    actor, obs, actions, adv, old_lp = make_problem(n=1024)
    with torch.no_grad():
        old_mean, old_log_std = actor.mean_net(obs).clone(), actor.log_std.clone()
    stats = trpo_step(actor, obs, actions, adv, old_lp, TRPOConfig(max_kl=0.01, fisher_fraction=fisher_fraction))
    assert stats["policy/accepted"] == 1.0  # the problem is learnable: a step must be taken
    kl = exact_kl(actor, obs, old_mean, old_log_std)
    assert 0.0 < kl <= 0.01
    assert stats["policy/kl"] == pytest.approx(kl, rel=1e-4)
    assert stats["policy/step_norm"] > 0.0 and stats["policy/surrogate_gain"] > 0.0
    assert np.isfinite(stats["policy/entropy"])
