"""The ``gail`` reward term: the discriminator's reward (eq. 10), or the true reward as a check."""

from __future__ import annotations

import numpy as np
import torch

from mixgail.rewards.gail import absorbing_bootstrap, gail_reward
from mixgail.rewards.term import RewardContext, RewardTerm


class GailTerm(RewardTerm):
    """r_D(s, a) from D's logits in ``reward_form`` (-log D: eq. 10).

    ``reward_form == "env"`` puts the env's true reward in this slot instead (the sanity check
    of the RL machinery; never imitation). With ``absorbing`` (DAC), a terminated step's reward
    also holds the absorbing state's discounted value (:func:`absorbing_bootstrap`).
    """

    name = "gail"

    def __init__(self, reward_form: str, absorbing: bool, gamma: float) -> None:
        self.reward_form = reward_form
        self.absorbing = absorbing
        self.gamma = gamma

    def compute(self, ctx: RewardContext) -> tuple[np.ndarray, dict[str, float]]:
        stats: dict[str, float] = {}
        if self.reward_form == "env":
            rewards = ctx.batch.rewards["env"].reshape(-1).astype(np.float32)
        else:
            with torch.no_grad():
                rewards = gail_reward(ctx.disc(ctx.obs, ctx.actions), self.reward_form).numpy()
                if self.absorbing:  # DAC: terminated steps enter the absorbing state
                    r_abs = float(gail_reward(ctx.disc.absorbing_logits(1), self.reward_form)[0])
                    rewards = absorbing_bootstrap(rewards, ctx.batch.terminated.reshape(-1), r_abs, self.gamma)
                    stats["absorbing"] = r_abs
        stats["mean"] = float(rewards.mean())
        return rewards, stats
