"""The settings of a behaviour-cloning run (``mixgail train --algo bc``): :class:`BCConfig`.

The run (:mod:`mixgail.trainers.bc`) imports torch, which takes seconds; ``mixgail train
--help`` is generated from this config's fields (:mod:`mixgail.cli.options`), so the config
lives here, free of torch, scipy and numba.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

from mixgail.algos.configs import DEFAULT_ENT_COEF, DEFAULT_MIN_LOG_STD
from mixgail.config_fields import OPTION, check_number, check_widths, option_name
from mixgail.errors import MixgailError
from mixgail.evaluation import EVAL_SEED


def _option(name: str) -> str:
    """The ``mixgail train`` option of BCConfig field ``name`` (what the error messages name)."""
    return option_name(BCConfig, name)


@dataclass(frozen=True)
class BCConfig:
    """Hyperparameters of a behaviour-cloning run (each docstring is the ``mixgail train --algo bc``
    option's help; a field shared with :class:`~mixgail.trainers.config.AdversarialConfig` keeps
    its name, option and meaning)."""

    env: str = "mixgail/RCCar-v0"
    """Gymnasium env id, e.g. RCCar-v0 (the datasets must fit its spaces)."""
    expert: str = ""
    """Path of the expert dataset."""
    steps: int = 10_000
    """Gradient steps (minibatches); BC takes no env steps to learn."""
    seed: int = 0
    """Seed of everything (envs, networks, sampling; sub-env i gets seed + i)."""
    batch_size: int = 256
    """Pairs per gradient step."""
    lr: float = 3e-4
    """Adam learning rate."""
    ent_coef: float = DEFAULT_ENT_COEF
    """Weight of the entropy bonus in the BC loss."""
    min_log_std: float = DEFAULT_MIN_LOG_STD
    """Floor on the actor's log-std (keeps exploration for any RL that follows)."""
    policy_hidden: tuple[int, ...] = (64, 64)
    """Hidden widths of the actor."""
    log_std_init: float = -0.5
    """Initial log-std of the Gaussian actor."""
    eval_every: int = 1_000
    """Evaluate on the true reward every this many gradient steps."""
    eval_episodes: int = 10
    """Episodes per evaluation (deterministic policy), played from the env's fixed evaluation
    reset seeds (the same for every seed and method; docs/evaluation.md)."""
    eval_seed: int = EVAL_SEED
    """First reset seed of the evaluation episodes (as ``mixgail train``'s ``--eval-seed``)."""
    torch_threads: int = field(default=1, metadata={OPTION: "--threads"})
    """torch.set_num_threads for this run (1 per worker in sweeps)."""
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    """Keyword arguments for the env constructor."""

    def __post_init__(self) -> None:
        # The only write: normalising the widths as given, before anyone sees the config.
        object.__setattr__(self, "policy_hidden", tuple(int(h) for h in self.policy_hidden))
        self.validate()

    def validate(self) -> None:
        """Raise :class:`MixgailError` (one line, naming the option) for an invalid value."""
        for name, kind, low, inclusive in (
            ("steps", int, 0, False), ("batch_size", int, 1, True), ("eval_every", int, 1, True),
            ("eval_episodes", int, 1, True), ("eval_seed", int, 0, True), ("torch_threads", int, 1, True),
            ("lr", float, 0.0, False),
            ("ent_coef", float, 0.0, True), ("min_log_std", float, -math.inf, True),
            ("log_std_init", float, -math.inf, True),
        ):  # fmt: skip
            check_number(_option(name), getattr(self, name), kind, low, inclusive)
        check_widths(_option("policy_hidden"), self.policy_hidden)
        if not isinstance(self.env_kwargs, dict):
            raise MixgailError(f"{_option('env_kwargs')} must be a mapping of keyword arguments, got {self.env_kwargs!r}")

    def to_dict(self) -> dict[str, Any]:
        """Plain values for config.json."""
        d = dataclasses.asdict(self)
        d["policy_hidden"] = list(self.policy_hidden)
        return {"algo": "bc", **d}

    def replace(self, **changes: Any) -> BCConfig:
        """A copy with ``changes`` (checked again); the config itself is frozen."""
        return dataclasses.replace(self, **changes)
