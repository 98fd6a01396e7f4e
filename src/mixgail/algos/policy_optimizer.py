"""The policy step of the adversarial loop behind one small interface: TRPO or PPO.

The loop (trainers/adversarial.py) computes one advantage per row, combined over the reward
terms (A = A_D + eta * A_C for MixGAIL), and hands it to a :class:`PolicyOptimizer` bound to
the actor; the optimiser moves the actor and nothing else (the critics are fitted by the
loop). Whatever state an optimiser carries between steps (PPO: Adam moments and its shuffling
generator) comes back from ``state_dict`` so that a resumed run continues bit for bit.

Adding an optimiser: implement the protocol here, then add one line to
``mixgail.trainers.optimizers.OPTIMIZERS`` (docs/DESIGN.md, "Adding a policy optimiser").
"""

from __future__ import annotations

from typing import Any, Protocol

import torch

from mixgail.algos.configs import PPOConfig, TRPOConfig
from mixgail.algos.ppo import PPOBatch, ppo_update
from mixgail.algos.trpo import trpo_step
from mixgail.nets.actor import GaussianActor


class PolicyOptimizer(Protocol):
    """One policy step per iteration on a batch of N rows."""

    def step(
        self,
        obs_norm: torch.Tensor,
        actions: torch.Tensor,
        old_log_probs: torch.Tensor,
        advantages: torch.Tensor,
    ) -> dict[str, float]:
        """Update the bound actor in place.

        Args:
            obs_norm: (N, D) observations, normalised with the current normaliser.
            actions: (N, A) actor-space actions (unclipped samples).
            old_log_probs: (N,) log pi_old(actions | obs) under the current parameters.
            advantages: (N,) the combined advantage (not normalised; the optimiser does).

        Returns:
            A flat stats dict under ``policy/``, with at least ``policy/kl`` and
            ``policy/entropy``; the same keys every step.
        """
        ...

    def state_dict(self) -> dict[str, Any]:
        """Everything the next steps depend on besides the actor's weights (weights-only
        loadable: tensors, numbers, lists, dicts)."""
        ...

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state_dict` returned."""
        ...


class TRPOOptimizer:
    """:func:`mixgail.algos.trpo.trpo_step` on the bound actor; stateless between steps."""

    def __init__(self, actor: GaussianActor, config: TRPOConfig) -> None:
        self.actor = actor
        self.config = config

    def step(
        self, obs_norm: torch.Tensor, actions: torch.Tensor, old_log_probs: torch.Tensor, advantages: torch.Tensor
    ) -> dict[str, float]:
        return trpo_step(self.actor, obs_norm, actions, advantages, old_log_probs, self.config)

    def state_dict(self) -> dict[str, Any]:
        return {}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        pass


class PPOOptimizer:
    """PPO's clipped surrogate (:func:`mixgail.algos.ppo.ppo_update` without a critic) with
    its own Adam over the actor's parameters and its own minibatch shuffling generator.

    Args:
        actor: the actor to move.
        config: clip range, epochs, minibatch size, KL early stop, entropy bonus, grad-norm
            clip; its value-loss fields are not used (the loop fits the critics).
        lr: Adam's learning rate (constant).
        seed: seeds the shuffling generator.
    """

    def __init__(self, actor: GaussianActor, config: PPOConfig, lr: float, seed: int) -> None:
        self.actor = actor
        self.config = config
        self.optimizer = torch.optim.Adam(actor.parameters(), lr=lr, eps=1e-5)
        self.generator = torch.Generator().manual_seed(seed)

    def step(
        self, obs_norm: torch.Tensor, actions: torch.Tensor, old_log_probs: torch.Tensor, advantages: torch.Tensor
    ) -> dict[str, float]:
        batch = PPOBatch(obs_norm, actions, old_log_probs, advantages.to(obs_norm.dtype), returns={})
        return ppo_update(self.actor, None, self.optimizer, batch, self.config, generator=self.generator)

    def state_dict(self) -> dict[str, Any]:
        return {"adam": self.optimizer.state_dict(), "generator": self.generator.get_state()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.optimizer.load_state_dict(state["adam"])
        self.generator.set_state(state["generator"])
