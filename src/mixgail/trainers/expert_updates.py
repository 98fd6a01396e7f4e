"""The expert trainer's update per policy optimiser: what ``mixgail expert --optimizer NAME`` runs.

The expert trainer (:mod:`mixgail.trainers.rl`) learns its critic with the policy, so its step is
not the adversarial loop's :class:`~mixgail.algos.policy_optimizer.PolicyOptimizer` (which sees
only the combined advantage and leaves the critics to the loop); each optimiser's
``OPTIMIZERS`` entry (:mod:`mixgail.trainers.optimizers`) builds both, and the trainer reads the
entry, never the optimiser's name.

- PPO: one Adam over the actor and the critic (``lr``, linearly annealed to 0 over the budget
  with ``anneal_lr``), one joint loss per minibatch (:func:`mixgail.algos.ppo.ppo_update`).
- TRPO: the natural-gradient step on the actor (:func:`mixgail.algos.trpo.trpo_step`), then the
  critic's regression with its own Adam (``critic_lr``, :func:`mixgail.algos.critic_fit.fit_critic`).

Both draw their minibatches from the trainer's shuffling generator, and the Adam they build is
``state.pt``'s ``optimizer`` entry, as it has always been.
"""

from __future__ import annotations

from typing import Any, Protocol

import torch

from mixgail.algos.critic_fit import fit_critic
from mixgail.algos.ppo import PPOBatch, ppo_update
from mixgail.algos.trpo import trpo_step
from mixgail.nets.actor import GaussianActor
from mixgail.nets.critic import MultiHeadCritic
from mixgail.trainers.common import PolicyInputs

ExpertRunConfig = Any
"""The run's :class:`mixgail.trainers.rl_config.ExpertConfig`. Not imported: the config checks its
optimiser against ``OPTIMIZERS``, whose entries build these updates, so they sit below it."""


class ExpertUpdate(Protocol):
    """One expert iteration's learning step, after the advantages."""

    optimizer: torch.optim.Optimizer
    """The Adam it steps (``state.pt``'s ``optimizer``)."""

    def step(self, inputs: PolicyInputs, advantages: torch.Tensor, returns: dict[str, torch.Tensor],
             values: dict[str, torch.Tensor], env_steps: int) -> dict[str, float]:
        """Update the actor and the critic in place; returns flat ``policy/`` and ``critic/`` stats.

        Args:
            inputs: the batch as the policy sees it (N rows).
            advantages: (N,) GAE advantages of the ``env`` head.
            returns: {head: (N,)} value targets.
            values: {head: (N,)} the critic's values at collection time.
            env_steps: env steps done, this batch's included (the learning-rate schedule).
        """


class PPOExpertUpdate:
    """PPO's joint actor-critic update (one Adam, ``eps=1e-5``)."""

    def __init__(self, config: ExpertRunConfig, actor: GaussianActor, critic: MultiHeadCritic,
                 generator: torch.Generator) -> None:
        self.config, self.actor, self.critic, self.generator = config, actor, critic, generator
        params = list(actor.parameters()) + list(critic.parameters())
        self.optimizer = torch.optim.Adam(params, lr=config.lr, eps=1e-5)

    def step(self, inputs: PolicyInputs, advantages: torch.Tensor, returns: dict[str, torch.Tensor],
             values: dict[str, torch.Tensor], env_steps: int) -> dict[str, float]:
        config = self.config
        if config.anneal_lr:
            for group in self.optimizer.param_groups:
                group["lr"] = config.lr * max(0.0, 1.0 - env_steps / config.steps)
        batch = PPOBatch(obs_norm=inputs.obs_norm, actions=inputs.actions, old_log_probs=inputs.old_log_probs,
                         advantages=advantages, returns=returns, old_values=values)  # fmt: skip
        return ppo_update(self.actor, self.critic, self.optimizer, batch, config.ppo, generator=self.generator)


class TRPOExpertUpdate:
    """TRPO's policy step, then the critic's fit (its own Adam)."""

    def __init__(self, config: ExpertRunConfig, actor: GaussianActor, critic: MultiHeadCritic,
                 generator: torch.Generator) -> None:
        self.config, self.actor, self.critic, self.generator = config, actor, critic, generator
        self.optimizer = torch.optim.Adam(critic.parameters(), lr=config.critic_lr)

    def step(self, inputs: PolicyInputs, advantages: torch.Tensor, returns: dict[str, torch.Tensor],
             values: dict[str, torch.Tensor], env_steps: int) -> dict[str, float]:
        config = self.config
        stats = trpo_step(self.actor, inputs.obs_norm, inputs.actions, advantages, inputs.old_log_probs, config.trpo)
        stats.update(fit_critic(self.critic, inputs.obs_norm, returns, self.optimizer, config.critic_epochs,
                                config.critic_minibatch, generator=self.generator))  # fmt: skip
        return stats
