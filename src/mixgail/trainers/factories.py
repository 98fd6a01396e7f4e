"""The factories that pick, per method, its reward terms, critic heads, weights and D's loss.

A method (``AdversarialConfig.algo``) is one :class:`MethodSpec` line in :data:`METHODS`; a
reward term is one factory line in :data:`TERMS` (docs/DESIGN.md, "Adding a reward term").
The adversarial loop reads both and never branches on a method's name.

- ``gail``: terms (gail,), fixed weights, the plain discriminator loss.
- ``mixgail``: terms (gail, cor), ``{gail: 1, cor: eta}`` on eta's schedule (eqs. 10, 12-13).
- ``mixgail-gradient``: terms (gail,), negatives in D's loss with weight eta (eqs. 15-16).
- ``2iwil``: terms (gail,), an unlabelled pool on D's demonstration side weighted by each pair's
  normalised confidence, predicted by a semi-supervised classifier where hidden (Wu et al. 2019,
  Sec. 4.1; :mod:`mixgail.trainers.iwil`).
- ``ic-gail``: terms (gail,), the pool against the mixture of the policy and the pool's
  non-optimal part, taken from its labelled fraction (Wu et al. 2019, Sec. 4.2;
  :mod:`mixgail.trainers.ic_gail`).

What D draws on besides the policy batch, with which per-pair weights and loss, is the method's
``make_demos`` (:class:`mixgail.trainers.demo_sides.DiscDemos`); docs/confidence_gail.md.

The policy optimiser (TRPO or PPO) is picked separately (:mod:`mixgail.trainers.optimizers`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

from mixgail.algos.weights import EtaWeights, FixedWeights
from mixgail.errors import MixgailError
from mixgail.plugins import METHOD_GROUP, load_plugins
from mixgail.trainers.sections import section_keys

# The reward terms and losses import torch (and numba), which takes seconds; the factories
# import them when they run, so that AdversarialConfig, which reads METHODS, and with it
# the CLI's --help stay free of them.
if TYPE_CHECKING:
    import torch

    from mixgail.algos.weights import WeightSchedule
    from mixgail.data.demonstrations import Demonstrations
    from mixgail.rewards.term import RewardTerm
    from mixgail.trainers.demo_sides import DiscDemos

RunConfig = Any
"""The run's :class:`mixgail.trainers.config.AdversarialConfig`, passed to every factory here and
in :mod:`mixgail.trainers.optimizers`, which read its settings. Not imported, not even for type
checking: the config checks its values against these tables (:data:`METHODS`, :data:`TERMS`,
``OPTIMIZERS``), so they sit below it (docs/DESIGN.md, "Conventions")."""

TermFactory = Callable[[RunConfig, "Demonstrations", "Demonstrations | None"], "RewardTerm"]
"""(config, expert, negative) -> the run's term (negative None for a method without negatives;
expert: the method's demonstration side, a pool for 2IWIL and IC-GAIL)."""

DemoFactory = Callable[[RunConfig, "Mapping[str, Demonstrations]"], "DiscDemos"]
"""(config, {role: dataset} of the method's roles) -> what D draws on besides the policy batch."""


class DiscLoss(Protocol):
    def __call__(self, logits_policy: torch.Tensor, logits_expert: torch.Tensor,
                 logits_negative: torch.Tensor | None, eta: float, **weights: torch.Tensor) -> torch.Tensor:
        """The scalar loss of one discriminator minibatch; logits (M,) each; ``weights``:
        ``expert_weights`` / ``negative_weights`` (M,), given only for a set that has them."""


def _make_gail(config: RunConfig, expert: Demonstrations, negative: Demonstrations | None) -> RewardTerm:
    from mixgail.rewards.gail_term import GailTerm

    return GailTerm(config.reward_form, config.absorbing, config.gamma)


def _make_cor(config: RunConfig, expert: Demonstrations, negative: Demonstrations | None) -> RewardTerm:
    if negative is None:
        raise MixgailError("the cor reward term needs a negative dataset (--negative PATH)")
    from mixgail.rewards.constraint import ConstraintReward
    from mixgail.rewards.cor_term import CorTerm, absorbing_cor

    cor = ConstraintReward(expert.states, negative.states, alpha=config.alpha, form=config.cor_form,
                           method=config.cor_method, seed=config.seed)
    absorbing = absorbing_cor(expert.terminated, negative.terminated) if config.cor_absorbing else None
    return CorTerm(cor, config.cor_offset, absorbing, config.gamma)


TERMS: dict[str, TermFactory] = {
    "gail": _make_gail,
    "cor": _make_cor,
}
"""Reward term name -> factory. The name keys the buffer slot, the critic head, the weight and
the log prefix."""


def _plain_loss(logits_policy: torch.Tensor, logits_expert: torch.Tensor,
                logits_negative: torch.Tensor | None, eta: float,
                expert_weights: torch.Tensor | None = None) -> torch.Tensor:
    from mixgail.rewards.gail import discriminator_loss

    return discriminator_loss(logits_policy, logits_expert, expert_weights)  # Algorithm 1 line 3 (2IWIL: weighted)


def _negative_loss(logits_policy: torch.Tensor, logits_expert: torch.Tensor,
                   logits_negative: torch.Tensor | None, eta: float) -> torch.Tensor:
    assert logits_negative is not None
    from mixgail.rewards.gail import gradient_affecting_loss

    return gradient_affecting_loss(logits_policy, logits_expert, logits_negative, eta)  # eq. 16


def _role_demos(config: RunConfig, datasets: Mapping[str, Demonstrations]) -> DiscDemos:
    """GAIL's and MixGAIL's demonstration sides: the expert set, unweighted, and with
    ``disc_negatives`` the negative set on the policy side (eq. 16); the method's ``disc_loss``."""
    from mixgail.trainers.demo_sides import DiscDemos

    spec = method_spec(config.algo)
    return DiscDemos(datasets["expert"], "expert", spec.disc_loss,
                     policy_side=datasets["negative"] if spec.disc_negatives else None)


def _iwil_demos(config: RunConfig, datasets: Mapping[str, Demonstrations]) -> DiscDemos:
    from mixgail.trainers.iwil import make_iwil_demos

    return make_iwil_demos(config, datasets)


def _ic_gail_demos(config: RunConfig, datasets: Mapping[str, Demonstrations]) -> DiscDemos:
    from mixgail.trainers.ic_gail import make_ic_gail_demos

    return make_ic_gail_demos(config, datasets)


_ETA, _COR = section_keys("eta"), section_keys("cor")
"""The eta schedule's settings and CoR's (the sections of mixgail.trainers.sections)."""


@dataclass(frozen=True)
class MethodSpec:
    """What one adversarial method is made of."""

    terms: tuple[str, ...]
    """Reward terms (names in :data:`TERMS`) = critic heads, in the order of the advantage sum."""
    make_weights: Callable[[RunConfig], WeightSchedule]
    """The run's weight schedule ``{term: weight}`` (and eta)."""
    disc_loss: DiscLoss = _plain_loss
    """The discriminator's minibatch loss (read by the default ``make_demos``)."""
    disc_negatives: bool = False
    """Whether each discriminator minibatch also draws negatives (for ``disc_loss``; read by the
    default ``make_demos``)."""
    make_demos: DemoFactory = _role_demos
    """What D draws on besides the policy batch, with its per-pair weights and its loss
    (default: the expert set, and the negatives with ``disc_negatives``, ``disc_loss``)."""
    roles: tuple[str, ...] = ("expert",)
    """The dataset roles the method takes (names in :data:`mixgail.data.demonstrations.ROLES`:
    ``expert``, ``negative``, ``unlabelled``), each given as ``--ROLE PATH``; every one is
    required and no other is accepted."""
    settings: tuple[str, ...] = ()
    """The method settings it reads: flat keys of the methods' sections
    (:data:`mixgail.trainers.sections.SECTION_KEYS`: ``eta0``, ``alpha``, ...). Any other of
    those keys is refused when changed from its default and left out of the run's config.json,
    as the other optimisers' settings are; the settings every method reads (``gamma``,
    ``disc_lr``, ...) belong to no section."""
    default_eta_schedule: str = "conditional"
    """eta_schedule when the config leaves it None."""
    paper_eta_schedule: str | None = None
    """eta_schedule that ``--paper`` picks when none is given (None: the default's is the paper's,
    or the method has no eta)."""
    conditional_eta: bool = True
    """Whether the conditional eta rule applies (it needs the critic of the eta-weighted term)."""

    @property
    def uses_negative(self) -> bool:
        """Whether the method consumes negative demonstrations."""
        return "negative" in self.roles


def _eta_weights(term: str | None) -> Callable[[RunConfig], WeightSchedule]:
    def make(config: RunConfig) -> WeightSchedule:
        return EtaWeights(term, config.eta0, str(config.eta_schedule), config.eta_decay)

    return make


def _gail_weights(config: RunConfig) -> WeightSchedule:
    return FixedWeights({"gail": 1.0})


METHODS: dict[str, MethodSpec] = {
    "gail": MethodSpec(("gail",), _gail_weights),
    # Constant eta by default: with the centred CoR the term no longer pays for length, so
    # there is no bias left for a decay to remove, and on Racing-v0 the decay took CoR's weight
    # away before the policy reached the corner where the negatives crash (docs/rewards.md).
    # The paper's MixGAIL decays eta by eqs. 12-13 ("MG (decay)"); --paper picks that.
    "mixgail": MethodSpec(("gail", "cor"), _eta_weights("cor"), roles=("expert", "negative"),
                          settings=(*_ETA, *_COR), default_eta_schedule="constant", paper_eta_schedule="conditional"),
    "mixgail-gradient": MethodSpec(
        ("gail",), _eta_weights(None), _negative_loss, disc_negatives=True, roles=("expert", "negative"),
        settings=_ETA, default_eta_schedule="exponential", conditional_eta=False,
    ),
    "2iwil": MethodSpec(("gail",), _gail_weights, make_demos=_iwil_demos, roles=("unlabelled",),
                        settings=("labelled_fraction", "confidence_steps")),
    "ic-gail": MethodSpec(("gail",), _gail_weights, make_demos=_ic_gail_demos, roles=("unlabelled",),
                          settings=("labelled_fraction",)),
}
"""``AdversarialConfig.algo`` -> its :class:`MethodSpec`."""


BASELINE_ALGO = "gail"
"""The method a report compares every column with when no ``--baseline`` names a column (the
first column that runs it; mixgail/experiments/report.py and summary.py)."""


def is_default_baseline(algo: str) -> bool:
    """Whether a column running ``algo`` is a report's default baseline (:data:`BASELINE_ALGO`)."""
    return algo == BASELINE_ALGO


def method_spec(algo: str) -> MethodSpec:
    """The spec of ``algo``; a one-line MixgailError for an unknown name."""
    if algo not in METHODS:
        raise MixgailError(f"unknown algo {algo!r}; known: {', '.join(METHODS)}")
    return METHODS[algo]


def check_terms(terms: tuple[str, ...]) -> None:
    """Every name a known reward term, none twice; else a one-line MixgailError."""
    for name in terms:
        if name not in TERMS:
            raise MixgailError(f"unknown reward term {name!r}; known: {', '.join(TERMS)}")
    if len(set(terms)) != len(terms):
        raise MixgailError(f"reward terms named twice in {', '.join(terms)}")


def make_disc_stabilisers(config: RunConfig) -> dict[str, Any]:
    """The discriminator fit's stabilisers that ``config`` switches on, as keyword arguments of
    :class:`mixgail.algos.discriminator_fit.DiscriminatorFit` (``penalty``, ``replay``,
    ``gate``; one left out is off). The same for every method; docs/discriminator.md."""
    from mixgail.algos.disc_stabilisers import AccuracyGate, GradientPenalty, PolicyReplay

    parts: dict[str, Any] = {}
    if config.disc_grad_penalty > 0:
        parts["penalty"] = GradientPenalty(config.disc_grad_penalty, config.disc_grad_penalty_target)
    if config.disc_replay > 1:
        parts["replay"] = PolicyReplay(config.disc_replay)
    if config.disc_max_accuracy < 1:
        parts["gate"] = AccuracyGate(config.disc_max_accuracy)
    return parts


def make_terms(config: RunConfig, expert: Demonstrations, negative: Demonstrations | None) -> list[RewardTerm]:
    """The run's reward terms, in the method's order."""
    terms = method_spec(config.algo).terms
    check_terms(terms)
    made = [TERMS[name](config, expert, negative) for name in terms]
    for name, term in zip(terms, made):
        if term.name != name:
            raise MixgailError(f"the factory of reward term {name!r} made a term named {term.name!r}")
    return made



# Methods of other packages (entry points in mixgail.plugins.METHOD_GROUP): they join METHODS
# here, when this module is first imported, so every table built from METHODS has them.
METHODS.update(load_plugins(METHOD_GROUP, MethodSpec, METHODS))
