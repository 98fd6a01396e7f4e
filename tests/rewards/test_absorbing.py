"""DAC absorbing states (docs/rewards.md): built at terminations, never at truncations."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from mixgail.errors import MixgailError
from mixgail.nets.discriminator import Discriminator
from mixgail.rewards.gail import absorbing_bootstrap
from mixgail.trainers.adversarial import AdversarialTrainer
from mixgail.trainers.config import AdversarialConfig


def test_absorbing_value_is_added_at_terminations_only():
    rewards = np.array([[1.0, 1.0], [1.0, 1.0], [1.0, 1.0]], np.float32)  # (T=3, B=2)
    terminated = np.array([[False, False], [True, False], [False, False]])
    # (Truncations are not an input at all: a truncated step bootstraps from its next obs in GAE.)
    out = absorbing_bootstrap(rewards, terminated, absorbing_reward=0.5, gamma=0.9)
    # gamma * r_abs / (1 - gamma) = 0.9 * 0.5 / 0.1 = 4.5 on the one terminated step.
    np.testing.assert_allclose(out, [[1.0, 1.0], [5.5, 1.0], [1.0, 1.0]], rtol=1e-6)
    assert rewards[1, 0] == 1.0  # the input is not modified
    with pytest.raises(MixgailError, match="gamma < 1"):
        absorbing_bootstrap(rewards, terminated, 0.5, gamma=1.0)


def test_the_discriminator_has_one_absorbing_input():
    torch.manual_seed(0)
    d = Discriminator(3, 1, hidden=(8,), absorbing=True)
    obs, act = torch.randn(4, 3), torch.rand(4, 1) * 2 - 1
    assert d(obs, act).shape == (4,) and d.absorbing_logits(5).shape == (5,)
    logits = d.absorbing_logits(2)
    assert torch.equal(logits[0], logits[1])  # one state, whatever the count
    # Its input is the indicator alone: zero state and action, indicator 1.
    x = torch.zeros(1, 3 + 1 + 1)
    x[0, 3] = 1.0
    assert torch.allclose(d.net(x).squeeze(-1), logits[:1])
    with pytest.raises(ValueError):
        Discriminator(3, 1).absorbing_logits(1)


def test_trainer_adds_absorbing_samples_per_terminated_transition(pendulum_expert):
    config = AdversarialConfig(algo="gail", env="Pendulum-v1", steps=256, num_envs=2, rollout_steps=128,
                               eval_every=10**6, eval_episodes=1, absorbing=True, disc_minibatch=64)
    trainer = AdversarialTrainer(config, pendulum_expert)
    seen = []
    original = trainer.disc.absorbing_logits
    trainer.disc.absorbing_logits = lambda count: (seen.append(count), original(count))[1]
    obs, actions = torch.randn(128, 3), torch.zeros(128, 1)
    terminated = torch.zeros(128, dtype=torch.bool)
    terminated[[3, 70, 71]] = True
    trainer.update_discriminator(obs, actions, terminated)
    # Two minibatches of 64 per pass: the policy side gets exactly 3 absorbing samples in all;
    # Pendulum's expert data never terminates, so the expert side gets none.
    assert sum(seen[0::2]) == 3 and sum(seen[1::2]) == 0
