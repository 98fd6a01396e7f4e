"""The ``cor`` reward term: MixGAIL's constraint reward CoR(s; s_E, s_N), minus an offset."""

from __future__ import annotations

from typing import Any

import numpy as np

from mixgail.rewards.constraint import ConstraintReward
from mixgail.rewards.gail import absorbing_bootstrap
from mixgail.rewards.term import RewardContext, RewardTerm


def absorbing_cor(expert_terminated: np.ndarray, negative_terminated: np.ndarray) -> float:
    """CoR of the absorbing state that terminated episodes enter (docs/rewards.md).

    As in DAC, every terminated demonstration pair adds one absorbing sample to its set. The
    absorbing state is at distance 0 from those samples and infinitely far from every real
    state, so in the kernel-ratio form ``mean_e K / (mean_e K + mean_n K)`` each mean is the
    set's share of absorbing samples, ``f = n_term / (n + n_term)``::

        CoR(s_abs) = f_E / (f_E + f_N)          (0.5 where neither set terminates)

    Args:
        expert_terminated: (N_E,) bool, the expert pairs that end their episode by termination.
        negative_terminated: (N_N,) bool, the same for the negative pairs.
    """
    def share(terminated: np.ndarray) -> float:
        n_term = float(np.count_nonzero(terminated))
        return n_term / (len(terminated) + n_term) if len(terminated) else 0.0

    f_e, f_n = share(expert_terminated), share(negative_terminated)
    return 0.5 if f_e + f_n == 0 else f_e / (f_e + f_n)


class CorTerm(RewardTerm):
    """CoR(s) - ``offset`` for every transition; ``reward/cor_mean`` logs CoR itself.

    With ``absorbing`` (CoR of the absorbing state, :func:`absorbing_cor`), a terminated step
    also gets that state's discounted value ``gamma * (absorbing - offset) / (1 - gamma)``
    (:func:`mixgail.rewards.gail.absorbing_bootstrap`), logged as ``reward/cor_absorbing``.

    The :class:`ConstraintReward` (its standardisation and, for method knn, its cluster index) is
    built once per run and is the term's checkpointed state.
    """

    name = "cor"

    def __init__(self, cor: ConstraintReward, offset: float, absorbing: float | None = None,
                 gamma: float = 0.99) -> None:
        self.cor = cor
        self.offset = offset
        self.absorbing = absorbing
        self.gamma = gamma

    def compute(self, ctx: RewardContext) -> tuple[np.ndarray, dict[str, float]]:
        cor = self.cor(ctx.obs.numpy()).astype(np.float32)
        rewards = cor - np.float32(self.offset)
        stats = {"mean": float(cor.mean())}
        if self.absorbing is not None:
            rewards = absorbing_bootstrap(rewards, ctx.batch.terminated.reshape(-1),
                                          self.absorbing - self.offset, self.gamma)
            stats["absorbing"] = self.absorbing
        return rewards, stats

    def state_dict(self) -> dict[str, Any]:
        return self.cor.state_dict()

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.cor = ConstraintReward.from_state_dict(state)
