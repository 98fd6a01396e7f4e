import math

import pytest
import torch

from mixgail.errors import MixgailError
from mixgail.nets.actor import GaussianActor
from mixgail.nets.critic import MultiHeadCritic
from mixgail.nets.mlp import mlp


def test_mlp_shapes():
    net = mlp(5, 3, hidden=(16, 8))
    assert net(torch.zeros(4, 5)).shape == (4, 3)
    assert mlp(5, 2, hidden=())(torch.zeros(1, 5)).shape == (1, 2)


def test_actor_distribution_log_prob_entropy():
    torch.manual_seed(0)
    actor = GaussianActor(4, 2, log_std_init=-0.5)
    obs = torch.randn(6, 4)
    dist = actor(obs)
    assert dist.mean.shape == (6, 2)
    torch.testing.assert_close(dist.stddev, torch.full((6, 2), math.exp(-0.5)))
    actions = torch.randn(6, 2)
    expected = torch.distributions.Normal(dist.mean, dist.stddev).log_prob(actions).sum(-1)
    torch.testing.assert_close(actor.log_prob(obs, actions), expected)
    # entropy of a diagonal Gaussian: sum_i 0.5 * log(2 pi e sigma_i^2)
    h = 2 * (0.5 * math.log(2 * math.pi * math.e) - 0.5)
    torch.testing.assert_close(actor.entropy(obs), torch.full((6,), h))


def test_critic_heads_are_separate_networks():
    critic = MultiHeadCritic(3, ["gail", "cor"], hidden=(8,))
    out = critic(torch.zeros(5, 3))
    assert set(out) == {"gail", "cor"} and out["gail"].shape == (5,)
    assert critic.heads == ["gail", "cor"]
    # no shared parameters between the heads
    ids = [{id(p) for p in critic.nets[k].parameters()} for k in critic.heads]
    assert not ids[0] & ids[1]
    with pytest.raises(MixgailError):
        MultiHeadCritic(3, ["a", "a"])
