"""Discriminator reward forms, losses (Algorithm 1 line 3; eq. 16) and diagnostics."""

from __future__ import annotations

import math

import pytest
import torch

from mixgail.errors import MixgailError
from mixgail.nets.discriminator import Discriminator
from mixgail.rewards.gail import (
    discriminator_loss,
    discriminator_stats,
    gail_reward,
    gradient_affecting_loss,
)


def test_reward_forms_follow_the_convention() -> None:
    logits = torch.tensor([-2.0, 0.0, 3.0])  # D = sigmoid(l): policy-like when large
    d = torch.sigmoid(logits)
    torch.testing.assert_close(gail_reward(logits, "-logD"), -torch.log(d))
    torch.testing.assert_close(gail_reward(logits, "log(1-D)"), torch.log(1 - d))
    torch.testing.assert_close(gail_reward(logits, "logit"), torch.log(1 - d) - torch.log(d))
    # Expert-like samples (small D) earn more under every form.
    for form in ("-logD", "log(1-D)", "logit"):
        r = gail_reward(logits, form)
        assert r[0] > r[1] > r[2]
    with pytest.raises(MixgailError, match="known forms"):
        gail_reward(logits, "nope")


def test_gradient_affecting_loss_against_eq16_by_hand() -> None:
    lp = torch.tensor([0.5, -1.0])
    le = torch.tensor([-0.3])
    ln = torch.tensor([1.2, 0.1, -0.4])
    eta = 0.3
    log = math.log
    sig = lambda x: 1 / (1 + math.exp(-x))  # noqa: E731
    e_pi_log_d = (log(sig(0.5)) + log(sig(-1.0))) / 2
    e_e_log_1md = log(1 - sig(-0.3))
    e_n_log_1md = (log(1 - sig(1.2)) + log(1 - sig(0.1)) + log(1 - sig(-0.4))) / 3
    objective = e_pi_log_d + e_e_log_1md - eta * (e_pi_log_d + e_n_log_1md)
    assert gradient_affecting_loss(lp, le, ln, eta).item() == pytest.approx(-objective, rel=1e-6)
    # eta = 0 is plain GAIL.
    assert gradient_affecting_loss(lp, le, ln, 0.0).item() == pytest.approx(discriminator_loss(lp, le).item())


def test_stats() -> None:
    stats = discriminator_stats(torch.tensor([2.0, -1.0, 3.0, 1.0]), torch.tensor([-2.0, 1.0]))
    assert stats["disc/policy_acc"] == 0.75
    assert stats["disc/expert_acc"] == 0.5
    assert 0 < stats["disc/entropy"] < math.log(2)
    undecided = discriminator_stats(torch.zeros(4), torch.zeros(4))
    assert undecided["disc/entropy"] == pytest.approx(math.log(2))


def test_discriminator_separates_separable_data() -> None:
    torch.manual_seed(0)
    expert_obs = torch.randn(256, 4) + torch.tensor([2.0, 0, 0, 0])
    policy_obs = torch.randn(256, 4) - torch.tensor([2.0, 0, 0, 0])
    actions = torch.zeros(256, 1)
    disc = Discriminator(4, 1, hidden=(32, 32))
    opt = torch.optim.Adam(disc.parameters(), lr=3e-3)
    for _ in range(200):
        loss = discriminator_loss(disc(policy_obs, actions), disc(expert_obs, actions))
        opt.zero_grad()
        loss.backward()
        opt.step()
    stats = discriminator_stats(disc(policy_obs, actions), disc(expert_obs, actions))
    assert stats["disc/expert_acc"] > 0.95 and stats["disc/policy_acc"] > 0.95
