"""The policy optimisers of the adversarial loop: TRPO is trpo_step itself, PPO improves the
surrogate, and PPO's state (Adam moments, shuffling generator) continues exactly."""

from __future__ import annotations

import copy

import torch

from mixgail.algos.policy_optimizer import PPOOptimizer, TRPOOptimizer
from mixgail.algos.configs import PPOConfig, TRPOConfig
from mixgail.algos.trpo import trpo_step
from mixgail.nets.actor import GaussianActor


def toy_batch(seed: int = 0, n: int = 1024) -> tuple[GaussianActor, tuple[torch.Tensor, ...]]:
    """A 3-dim observation, a 1-dim action; the advantage favours actions near obs[:, 0]."""
    torch.manual_seed(seed)
    actor = GaussianActor(3, 1, hidden=(32, 32))
    obs = torch.randn(n, 3)
    with torch.no_grad():
        actions = actor(obs).sample()
        old_log_probs = actor.log_prob(obs, actions)
    advantages = -(actions[:, 0] - obs[:, 0]) ** 2
    return actor, (obs, actions, old_log_probs, advantages)


def surrogate(actor: GaussianActor, batch: tuple[torch.Tensor, ...]) -> float:
    """E[ratio * A_normalised]: 0 at the old parameters (ratio 1, mean A 0)."""
    obs, actions, old_log_probs, adv = batch
    with torch.no_grad():
        ratio = (actor.log_prob(obs, actions) - old_log_probs).exp()
        return float((ratio * (adv - adv.mean()) / adv.std()).mean())


def test_ppo_step_improves_the_surrogate_and_moves_only_the_actor() -> None:
    actor, batch = toy_batch()
    optimizer = PPOOptimizer(actor, PPOConfig(epochs=5, minibatch_size=128, target_kl=None), lr=1e-3, seed=0)
    assert abs(surrogate(actor, batch)) < 1e-6
    stats = optimizer.step(*batch)
    assert surrogate(actor, batch) > 0.05
    assert stats["policy/epochs"] == 5.0 and stats["policy/kl"] > 0 and "policy/entropy" in stats
    assert not any(key.startswith("critic/") for key in stats)  # the loop fits its critics itself


def test_trpo_optimizer_is_trpo_step() -> None:
    actor, batch = toy_batch(1)
    twin = copy.deepcopy(actor)
    config = TRPOConfig(max_kl=0.01, fisher_fraction=0.2)
    obs, actions, old_log_probs, advantages = batch
    stats = TRPOOptimizer(actor, config).step(obs, actions, old_log_probs, advantages)
    expected = trpo_step(twin, obs, actions, advantages, old_log_probs, config)
    assert stats == expected and stats["policy/accepted"] == 1.0
    for p, q in zip(actor.parameters(), twin.parameters(), strict=True):
        assert torch.equal(p, q)
    assert TRPOOptimizer(actor, config).state_dict() == {}


def test_ppo_state_dict_continues_exactly(tmp_path) -> None:
    """Two steps in one go equal one step, a save (weights-only), a load and the second step."""
    config = PPOConfig(epochs=2, minibatch_size=100, target_kl=None)
    actor, batch = toy_batch(2)
    start = copy.deepcopy(actor.state_dict())
    straight = PPOOptimizer(actor, config, lr=3e-3, seed=7)
    straight.step(*batch)
    straight.step(*batch)

    first, _ = toy_batch(2)
    first.load_state_dict(start)
    interrupted = PPOOptimizer(first, config, lr=3e-3, seed=7)
    interrupted.step(*batch)
    torch.save({"actor": first.state_dict(), "opt": interrupted.state_dict()}, tmp_path / "ckpt.pt")

    saved = torch.load(tmp_path / "ckpt.pt", weights_only=True)
    resumed_actor, _ = toy_batch(3)  # other weights, overwritten by the load
    resumed_actor.load_state_dict(saved["actor"])
    resumed = PPOOptimizer(resumed_actor, config, lr=3e-3, seed=0)  # other seed, overwritten too
    resumed.load_state_dict(saved["opt"])
    resumed.step(*batch)
    for p, q in zip(actor.parameters(), resumed_actor.parameters(), strict=True):
        assert torch.equal(p, q)
