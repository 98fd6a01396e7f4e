"""Reward terms as objects: the "add a reward term" recipe of docs/DESIGN.md done once, the
built-in methods' parts, and the one-line errors of a bad term name or eta schedule."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from mixgail.algos.weights import FixedWeights
from mixgail.errors import MixgailError
from mixgail.rewards.term import RewardContext, RewardTerm
from mixgail.trainers import factories
from mixgail.trainers.adversarial import AdversarialTrainer
from mixgail.trainers.config import AdversarialConfig
from mixgail.trainers.factories import METHODS, TERMS, MethodSpec


class BonusTerm(RewardTerm):
    """Step 1 of the recipe (the term's file): a constant reward of ``value`` per step."""

    name = "bonus"

    def __init__(self, value: float) -> None:
        self.value = value

    def compute(self, ctx: RewardContext) -> tuple[np.ndarray, dict[str, float]]:
        rewards = np.full(len(ctx.obs), self.value, dtype=np.float32)
        return rewards, {"mean": float(rewards.mean())}


@pytest.fixture
def bonus_method(monkeypatch):
    """Step 2 (the factory line) and a method that uses the term, removed after the test."""
    monkeypatch.setitem(TERMS, "bonus", lambda config, expert, negative: BonusTerm(0.25))
    monkeypatch.setitem(METHODS, "gail-bonus", MethodSpec(
        ("gail", "bonus"), lambda config: FixedWeights({"gail": 1.0, "bonus": 0.5}),
    ))  # fmt: skip (reads no method settings, as GAIL)
    return "gail-bonus"


def _config(algo: str, **kw) -> AdversarialConfig:
    base = dict(algo=algo, env="Pendulum-v1", steps=3 * 2 * 32, seed=3, num_envs=2, rollout_steps=32,
                eval_every=10**9, eval_episodes=1, checkpoint_every=2, critic_epochs=1, disc_minibatch=64)
    base.update(kw)
    return AdversarialConfig(**base)


def test_a_new_reward_term_gets_its_slot_head_weight_and_log(bonus_method, tmp_path, pendulum_expert) -> None:
    trainer = AdversarialTrainer(_config(bonus_method), pendulum_expert, None, tmp_path)
    assert trainer.critic.heads == ["gail", "bonus"]
    assert trainer.term_weights == {"gail": 1.0, "bonus": 0.5}
    trainer.train()
    with (tmp_path / "progress.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))[1:]  # the first row is the evaluation before training
    assert len(rows) == 3 and all(float(r["reward/bonus_mean"]) == 0.25 for r in rows)
    assert all(float(r["critic/bonus/loss"]) >= 0 for r in rows)  # its head was fitted
    assert trainer.state_dict()["bonus"] is None  # a stateless term checkpoints nothing


def test_the_new_terms_rewards_reach_the_buffer(bonus_method, tmp_path, pendulum_expert) -> None:
    trainer = AdversarialTrainer(_config(bonus_method), pendulum_expert, None)
    seen: dict[str, np.ndarray] = {}
    real = trainer.add_rewards

    def spy(batch, obs, actions):
        stats = real(batch, obs, actions)
        seen.update(batch.rewards)
        return stats

    trainer.add_rewards = spy
    trainer.iterate()
    assert seen["bonus"].shape == (32, 2) and np.all(seen["bonus"] == np.float32(0.25))
    assert set(seen) >= {"env", "gail", "bonus"}


def test_a_bad_term_name_is_one_line(monkeypatch) -> None:
    monkeypatch.setitem(METHODS, "gail-typo", MethodSpec(("gail", "bonsu"), METHODS["gail"].make_weights))
    with pytest.raises(MixgailError, match=r"unknown reward term 'bonsu'; known: gail, cor") as info:
        _config("gail-typo")
    assert "\n" not in str(info.value)


def test_the_builtin_methods_parts() -> None:
    assert {algo: spec.terms for algo, spec in METHODS.items()} == {
        "gail": ("gail",), "mixgail": ("gail", "cor"), "mixgail-gradient": ("gail",), "2iwil": ("gail",),
        "ic-gail": ("gail",)}
    assert [algo for algo, spec in METHODS.items() if spec.disc_negatives] == ["mixgail-gradient"]
    assert {algo: spec.roles for algo, spec in METHODS.items()} == {
        "gail": ("expert",), "mixgail": ("expert", "negative"), "mixgail-gradient": ("expert", "negative"),
        "2iwil": ("unlabelled",), "ic-gail": ("unlabelled",)}
    assert _config("mixgail-gradient").eta_schedule == "exponential"
    assert _config("mixgail").eta_schedule == "constant"  # with the centred CoR (docs/rewards.md)
    with pytest.raises(MixgailError, match="unknown algo 'gal'"):
        factories.method_spec("gal")


def test_mixgail_gradient_refuses_an_explicit_conditional_schedule() -> None:
    """It used to run exponential silently: it has no CoR critic for eqs. 12-13."""
    with pytest.raises(MixgailError, match="conditional needs a CoR critic") as info:
        _config("mixgail-gradient", eta_schedule="conditional")
    assert "\n" not in str(info.value)
    _config("gail", eta_schedule="conditional")  # GAIL ignores the schedule, as before
