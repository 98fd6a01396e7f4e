"""State-value critic with one named head per reward term."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from mixgail.errors import MixgailError
from mixgail.nets.mlp import mlp


class MultiHeadCritic(nn.Module):
    """V_name(s) for each reward term ``name`` (e.g. ``env``; ``gail`` and ``cor`` for MixGAIL).

    Each head is its own MLP (no shared trunk): the terms have very different scales (-log D is
    unbounded, CoR lies in (0, 1)) and, for MixGAIL, different dynamics as eta decays, so a
    shared trunk would let the larger loss dominate the features of the other head. The cost
    is one extra small MLP per head, negligible next to the rollout.

    Shapes: ``obs_norm`` (B, obs_dim) -> ``{name: (B,)}``.
    """

    def __init__(
        self,
        obs_dim: int,
        heads: Sequence[str],
        hidden: Sequence[int] = (64, 64),
        activation: type[nn.Module] = nn.Tanh,
    ) -> None:
        super().__init__()
        heads = list(heads)
        if not heads:
            raise MixgailError("a critic needs at least one head")
        if len(set(heads)) != len(heads):
            raise MixgailError(f"duplicate critic head names in {heads}")
        self.obs_dim = int(obs_dim)
        self.nets = nn.ModuleDict({name: mlp(obs_dim, 1, hidden, activation) for name in heads})

    @property
    def heads(self) -> list[str]:
        """The head names, in construction order."""
        return list(self.nets.keys())

    def forward(self, obs_norm: torch.Tensor) -> dict[str, torch.Tensor]:
        """Values of every head: ``{name: (B,)}``."""
        return {name: net(obs_norm).squeeze(-1) for name, net in self.nets.items()}

    def value(self, name: str, obs_norm: torch.Tensor) -> torch.Tensor:
        """Value of one head: (B,)."""
        return self.nets[name](obs_norm).squeeze(-1)
