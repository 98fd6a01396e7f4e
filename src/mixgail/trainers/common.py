"""Per-iteration helpers shared by the trainers (expert RL and adversarial imitation)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from mixgail.algos.advantage import gae
from mixgail.data.buffer import RolloutBatch
from mixgail.nets.critic import MultiHeadCritic
from mixgail.nets.policy import Policy


@dataclass
class PolicyInputs:
    """A rollout batch as flat torch tensors for the policy / critic steps (N = T * B)."""

    obs_norm: torch.Tensor
    """(N, D) observations normalised with the *current* normaliser."""
    next_obs_norm: torch.Tensor
    """(N, D) next (final where ended) observations, normalised the same way."""
    actions: torch.Tensor
    """(N, A) actor-space actions."""
    old_log_probs: torch.Tensor
    """(N,) log pi(actions | obs) under the current actor and normaliser."""


def policy_inputs(policy: Policy, batch: RolloutBatch) -> PolicyInputs:
    """Normalise the batch with the current normaliser and recompute the old log-probs.

    The rollout updates the normaliser after sampling, so the behaviour log-probs stored in
    the batch refer to slightly different statistics; recomputing them here makes the
    importance ratio exactly 1 at the start of the policy step.
    """
    flat = batch.flat()
    with torch.no_grad():
        obs_norm = policy.normalizer(torch.from_numpy(flat.obs))
        next_obs_norm = policy.normalizer(torch.from_numpy(flat.next_obs))
        # A copy, not a view of numpy memory: torch-allocated (64-byte aligned) inputs keep
        # vectorised kernels on the same code path run after run (bit-for-bit resume).
        actions = torch.tensor(flat.actions)
        old_log_probs = policy.actor.log_prob(obs_norm, actions)
    return PolicyInputs(obs_norm, next_obs_norm, actions, old_log_probs)


def head_advantages(
    critic: MultiHeadCritic,
    batch: RolloutBatch,
    inputs: PolicyInputs,
    rewards: dict[str, np.ndarray],
    gamma: float,
    lam: float,
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray], dict[str, np.ndarray]]:
    """GAE per critic head: ``rewards[name]`` (T, B) with head ``name``.

    Returns:
        (advantages, returns, values), each {name: (T, B) float32}.
    """
    t, b = batch.num_steps, batch.num_envs
    with torch.no_grad():
        values = {k: v.numpy().reshape(t, b) for k, v in critic(inputs.obs_norm).items()}
        next_values = {k: v.numpy().reshape(t, b) for k, v in critic(inputs.next_obs_norm).items()}
    advantages, returns = {}, {}
    for name in critic.heads:
        advantages[name], returns[name] = gae(
            rewards[name], values[name], next_values[name], batch.terminated, batch.truncated,
            gamma, lam,
        )
    return advantages, returns, values


def combine_advantages(advantages: dict[str, np.ndarray], weights: dict[str, float]) -> np.ndarray:
    """sum_k weights[k] * advantages[k], e.g. A = A_D + eta * A_C (Algorithm 1 line 4).

    Each term's advantage comes from its own critic and GAE, so changing eta re-weights the
    terms without refitting anything. Shapes (T, B) in, (T, B) out. Normalisation happens
    after combining (in the policy step).
    """
    missing = set(weights) - set(advantages)
    if missing:
        raise KeyError(f"no advantages for reward terms {sorted(missing)}")
    total = np.zeros_like(next(iter(advantages.values())), dtype=np.float32)
    for name, weight in weights.items():
        total += np.float32(weight) * advantages[name]
    return total
