"""The reward-term protocol: one named source of per-step reward for the adversarial loop.

A term's ``name`` keys everything about it (docs/DESIGN.md, "Adding a reward term"): the
buffer slot (``RolloutBatch.rewards[name]``), the critic head ``V_name``, its weight in the
advantage ``A = sum_k w_k A_k`` and the log prefix ``reward/<name>_``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from mixgail.data.buffer import RolloutBatch
from mixgail.nets.discriminator import Discriminator


@dataclass
class RewardContext:
    """What a term may read to reward one rollout batch (N = T * B transitions)."""

    batch: RolloutBatch
    """The rollout, time-major (T, B); ``batch.rewards["env"]`` holds the true reward."""
    obs: torch.Tensor
    """(N, D) float32 raw observations, flattened time-major."""
    actions: torch.Tensor
    """(N, A) float32 actor-space actions in [-1, 1]."""
    disc: Discriminator
    """The discriminator after this iteration's step (D_{i+1}, Algorithm 1 line 3)."""


class RewardTerm:
    """A reward term: ``name``, ``compute``, ``update``, ``state_dict`` / ``load_state_dict``.

    Subclasses set ``name`` and implement :meth:`compute`; a term that learns or keeps state
    also overrides :meth:`update` and the state methods, so that ``--resume`` stays exact.
    """

    name: str = ""

    def compute(self, ctx: RewardContext) -> tuple[np.ndarray, dict[str, float]]:
        """The term's reward of every transition and its stats.

        Returns:
            (rewards (N,) float32, stats): ``stats`` flat and unprefixed (the loop logs it as
            ``reward/<name>_<key>``), at least ``mean``, the value the term's log reports.
        """
        raise NotImplementedError

    def update(self, ctx: RewardContext) -> dict[str, float]:
        """Learn from the iteration's batch before :meth:`compute` (a fixed term: nothing);
        returns flat unprefixed stats, logged like :meth:`compute`'s."""
        return {}

    def state_dict(self) -> dict[str, Any] | None:
        """What the next iteration depends on besides the config (weights-only loadable);
        None: nothing (a checkpoint then records None under the term's name)."""
        return None

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`'s result."""
