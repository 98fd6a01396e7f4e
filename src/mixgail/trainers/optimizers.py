"""The policy optimisers an adversarial run can use (``AdversarialConfig.optimizer``).

One entry per optimiser: the :class:`AdversarialConfig` fields only it reads (a run of
another optimiser refuses them when changed, and leaves them out of its config.json) and the
factory that builds it from the config, bound to the actor.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from mixgail.trainers.factories import RunConfig
from mixgail.trainers.sections import section_keys

# The optimisers import torch, which takes seconds; the factories import them when they run,
# so that AdversarialConfig, which reads OPTIMIZERS, and with it the CLI's --help stay free of it.
if TYPE_CHECKING:
    from mixgail.algos.policy_optimizer import PolicyOptimizer
    from mixgail.nets.actor import GaussianActor


@dataclass(frozen=True)
class OptimizerEntry:
    fields: tuple[str, ...]
    """AdversarialConfig fields that only this optimiser reads: its section's flat keys
    (:func:`mixgail.trainers.sections.section_keys` of its name)."""
    make: Callable[[RunConfig, GaussianActor], PolicyOptimizer]
    """Build the optimiser for a run, bound to its actor."""


def _make_trpo(config: RunConfig, actor: GaussianActor) -> PolicyOptimizer:
    from mixgail.algos.policy_optimizer import TRPOOptimizer

    return TRPOOptimizer(actor, config.trpo)


def _make_ppo(config: RunConfig, actor: GaussianActor) -> PolicyOptimizer:
    from mixgail.algos.policy_optimizer import PPOOptimizer

    # seed + 3: the discriminator and critic generators use seed + 1 and seed + 2.
    return PPOOptimizer(actor, config.ppo, lr=config.ppo_lr, seed=config.seed + 3)


OPTIMIZERS: dict[str, OptimizerEntry] = {
    "trpo": OptimizerEntry(section_keys("trpo"), _make_trpo),
    "ppo": OptimizerEntry(section_keys("ppo"), _make_ppo),
}


def make_policy_optimizer(config: RunConfig, actor: GaussianActor) -> PolicyOptimizer:
    """The run's policy optimiser (``config.optimizer``), bound to ``actor``."""
    return OPTIMIZERS[config.optimizer].make(config, actor)
