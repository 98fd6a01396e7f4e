"""Gaussian MLP actor with a state-independent log standard deviation."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn
from torch.distributions import Normal

from mixgail.nets.mlp import mlp


class GaussianActor(nn.Module):
    """pi(a | s) = N(mu(s), diag(exp(log_std))^2) over actions in the *actor's* space.

    The actor works in a normalised action space where the env's Box bounds map to [-1, 1]
    (the mapping lives in :class:`mixgail.nets.policy.Policy`); it sees normalised observations.
    The log-std is one learned parameter per action dimension, shared by all states (the
    TRPO / PPO default for continuous control).

    Shapes: ``obs_norm`` (B, obs_dim), actions (B, act_dim).
    """

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        hidden: Sequence[int] = (64, 64),
        log_std_init: float = -0.5,
        activation: type[nn.Module] = nn.Tanh,
    ) -> None:
        super().__init__()
        self.obs_dim = int(obs_dim)
        self.act_dim = int(act_dim)
        self.mean_net = mlp(obs_dim, act_dim, hidden, activation, out_gain=0.01)
        self.log_std = nn.Parameter(torch.full((act_dim,), float(log_std_init)))

    def forward(self, obs_norm: torch.Tensor) -> Normal:
        """The action distribution for a batch: a Normal with batch shape (B, act_dim)."""
        mean = self.mean_net(obs_norm)
        return Normal(mean, self.log_std.exp().expand_as(mean))

    def log_prob(self, obs_norm: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """log pi(actions | obs), summed over action dimensions: (B,)."""
        return self(obs_norm).log_prob(actions).sum(dim=-1)

    def entropy(self, obs_norm: torch.Tensor) -> torch.Tensor:
        """Entropy of pi(. | obs), summed over action dimensions: (B,)."""
        return self(obs_norm).entropy().sum(dim=-1)
