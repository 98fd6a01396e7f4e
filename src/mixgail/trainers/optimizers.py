"""The policy optimisers: ``AdversarialConfig.optimizer`` and ``ExpertConfig.algo`` name one.

One entry per optimiser: the :class:`AdversarialConfig` fields only it reads, its section of
:data:`mixgail.trainers.sections.SECTION_KEYS` (a run of another optimiser refuses them when
changed, and leaves them out of its config.json), the factory that builds its adversarial policy
step from the config, bound to the actor, and the one that builds its expert update
(:mod:`mixgail.trainers.expert_updates`: with ``mixgail expert`` it also learns the critic).
Both trainers read the entry, never an optimiser's name.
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
    import torch

    from mixgail.algos.policy_optimizer import PolicyOptimizer
    from mixgail.nets.actor import GaussianActor
    from mixgail.nets.critic import MultiHeadCritic
    from mixgail.trainers.expert_updates import ExpertRunConfig, ExpertUpdate


@dataclass(frozen=True)
class OptimizerEntry:
    fields: tuple[str, ...]
    """AdversarialConfig fields that only this optimiser reads: its section's flat keys
    (:func:`mixgail.trainers.sections.section_keys` of its name)."""
    make: Callable[[RunConfig, GaussianActor], PolicyOptimizer]
    """Build the optimiser for a run, bound to its actor."""
    make_expert: Callable[[ExpertRunConfig, GaussianActor, MultiHeadCritic, torch.Generator], ExpertUpdate]
    """Build the expert run's update (``mixgail expert``): (config, actor, critic, the shuffling
    generator of its minibatches)."""


def _make_trpo(config: RunConfig, actor: GaussianActor) -> PolicyOptimizer:
    from mixgail.algos.policy_optimizer import TRPOOptimizer

    return TRPOOptimizer(actor, config.trpo)


def _make_ppo(config: RunConfig, actor: GaussianActor) -> PolicyOptimizer:
    from mixgail.algos.policy_optimizer import PPOOptimizer

    # seed + 3: the discriminator and critic generators use seed + 1 and seed + 2.
    return PPOOptimizer(actor, config.ppo, lr=config.ppo_lr, seed=config.seed + 3)


def _expert_trpo(config: ExpertRunConfig, actor: GaussianActor, critic: MultiHeadCritic,
                 generator: torch.Generator) -> ExpertUpdate:
    from mixgail.trainers.expert_updates import TRPOExpertUpdate

    return TRPOExpertUpdate(config, actor, critic, generator)


def _expert_ppo(config: ExpertRunConfig, actor: GaussianActor, critic: MultiHeadCritic,
                generator: torch.Generator) -> ExpertUpdate:
    from mixgail.trainers.expert_updates import PPOExpertUpdate

    return PPOExpertUpdate(config, actor, critic, generator)


OPTIMIZERS: dict[str, OptimizerEntry] = {
    "trpo": OptimizerEntry(section_keys("trpo"), _make_trpo, _expert_trpo),
    "ppo": OptimizerEntry(section_keys("ppo"), _make_ppo, _expert_ppo),
}


def make_policy_optimizer(config: RunConfig, actor: GaussianActor) -> PolicyOptimizer:
    """The run's policy optimiser (``config.optimizer``), bound to ``actor``."""
    return OPTIMIZERS[config.optimizer].make(config, actor)


def make_expert_update(config: ExpertRunConfig, actor: GaussianActor, critic: MultiHeadCritic,
                       generator: torch.Generator) -> ExpertUpdate:
    """The expert run's update (``config.algo``, the optimiser), on ``actor`` and ``critic``."""
    return OPTIMIZERS[config.algo].make_expert(config, actor, critic, generator)
