"""The ``cor`` reward term: MixGAIL's constraint reward CoR(s; s_E, s_N), minus an offset."""

from __future__ import annotations

from typing import Any

import numpy as np

from mixgail.rewards.constraint import ConstraintReward
from mixgail.rewards.term import RewardContext, RewardTerm


class CorTerm(RewardTerm):
    """CoR(s) - ``offset`` for every transition; ``reward/cor_mean`` logs CoR itself.

    The :class:`ConstraintReward` (its standardisation and, for method knn, its cluster index) is
    built once per run and is the term's checkpointed state.
    """

    name = "cor"

    def __init__(self, cor: ConstraintReward, offset: float) -> None:
        self.cor = cor
        self.offset = offset

    def compute(self, ctx: RewardContext) -> tuple[np.ndarray, dict[str, float]]:
        cor = self.cor(ctx.obs.numpy()).astype(np.float32)
        return cor - np.float32(self.offset), {"mean": float(cor.mean())}

    def state_dict(self) -> dict[str, Any]:
        return self.cor.state_dict()

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.cor = ConstraintReward.from_state_dict(state)
