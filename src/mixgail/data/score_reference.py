"""The score scale of an env's data: R_expert and R_random under the env's evaluation protocol.

Scaled performance is ``(R - R_random) / (R_expert - R_random)`` on every env
(docs/evaluation.md): 1.0 is the expert, 0.0 a uniformly random policy. Both references are
measured once, when the expert dataset is made, on exactly the episodes every run is
evaluated on (:class:`mixgail.evaluation.EvalProtocol`):

- ``expert_return``: the policy or scripted driver that made the dataset, re-run
  deterministically (mean action, no added noise);
- ``random_return``: uniformly random actions in the env's bounds (seeded).

So the expert scores 1.0 on its own reference by construction (exactly, for deterministic
envs: the same driver on the same start states), and every run that uses the dataset shares
one scale. The reference lives in the dataset's ``metadata.json`` under
``mixgail.score_reference`` and is copied into each run's ``config.json``. It need not sit on an
expert dataset (issue 30): an unlabelled pool gets its expert set's when it is mixed
(:mod:`mixgail.data.pool`), and ``mixgail datasets add-reference PATH --from EXPERT_SET`` copies
one onto any dataset (or ``--policy`` measures one), so a run on unlabelled and negative data
scores on the env's one scale. This module holds
the record only (datasets load without the envs); :func:`mixgail.evaluation.measure_score_reference`
measures it.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any

import numpy as np

from mixgail.errors import MixgailError


@dataclass(frozen=True)
class ScoreReference:
    """R_expert and R_random of one expert dataset under one evaluation protocol."""

    expert_return: float
    """Mean true return of the dataset's source, re-run deterministically on ``eval_seeds``."""
    random_return: float
    """Mean true return of uniformly random actions on ``eval_seeds``."""
    eval_seeds: tuple[int, ...]
    """The reset seeds of the episodes (one episode each): the protocol's."""
    source: str
    """The expert source that was re-run, e.g. ``scripted(speed_scale=1)``."""
    expert_returns: tuple[float, ...] = ()
    """(episodes,) the expert's return per episode, in seed order."""
    random_returns: tuple[float, ...] = ()
    """(episodes,) the random policy's return per episode, in seed order."""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.expert_return) and math.isfinite(self.random_return)):
            raise MixgailError("score_reference: expert_return and random_return must be finite")

    @property
    def usable(self) -> bool:
        """Whether the scale means something: the expert beats a random policy."""
        return self.expert_return > self.random_return

    def check_usable(self, where: str = "the expert dataset") -> None:
        """Raise a one-line MixgailError when the expert does not beat a random policy."""
        if not self.usable:
            raise MixgailError(
                f"{where}: the expert's return {self.expert_return:.4g} on the evaluation episodes is not above a "
                f"random policy's {self.random_return:.4g}; scaled performance would be meaningless"
            )

    @property
    def episodes(self) -> int:
        """Number of evaluation episodes the references were measured on."""
        return len(self.eval_seeds)

    def restricted(self, seeds: tuple[int, ...]) -> ScoreReference | None:
        """The reference on a subset of its episodes (exact: from the per-episode returns);
        None when ``seeds`` are not all among ``eval_seeds`` or the returns are not stored."""
        index = {s: i for i, s in enumerate(self.eval_seeds)}
        if not seeds or any(s not in index for s in seeds):
            return None
        if len(self.expert_returns) != self.episodes or len(self.random_returns) != self.episodes:
            return None
        pick = [index[s] for s in seeds]
        expert = tuple(self.expert_returns[i] for i in pick)
        random = tuple(self.random_returns[i] for i in pick)
        return ScoreReference(
            float(np.mean(expert)), float(np.mean(random)), tuple(seeds), self.source, expert, random
        )

    def scale(self, ret: float) -> float:
        """Scaled performance of an evaluation return: (R - R_random) / (R_expert - R_random)."""
        return (ret - self.random_return) / (self.expert_return - self.random_return)

    def to_dict(self) -> dict[str, Any]:
        return {
            "expert_return": self.expert_return,
            "random_return": self.random_return,
            "eval_seeds": list(self.eval_seeds),
            "episodes": self.episodes,
            "source": self.source,
            "expert_returns": list(self.expert_returns),
            "random_returns": list(self.random_returns),
        }

    @classmethod
    def from_dict(cls, d: Any, where: str = "score_reference") -> ScoreReference:
        """Rebuild from :meth:`to_dict` output, with one-line errors for malformed values."""
        if not isinstance(d, dict):
            raise MixgailError(f"{where}: expected a JSON object, got {type(d).__name__}")
        try:
            seeds = tuple(_int(s) for s in d["eval_seeds"])
            return cls(
                expert_return=_float(d["expert_return"]),
                random_return=_float(d["random_return"]),
                eval_seeds=seeds,
                source=str(d.get("source", "")),
                expert_returns=tuple(_float(x) for x in d.get("expert_returns", ())),
                random_returns=tuple(_float(x) for x in d.get("random_returns", ())),
            )
        except KeyError as exc:
            raise MixgailError(f"{where}: missing {exc.args[0]!r}") from None
        except (TypeError, ValueError) as exc:
            raise MixgailError(f"{where}: malformed value ({exc})") from None


def _float(x: Any) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        raise TypeError(f"expected a number, got {x!r}")
    return float(x)


def _int(x: Any) -> int:
    if isinstance(x, bool) or not isinstance(x, int):
        raise TypeError(f"expected an integer seed, got {x!r}")
    return int(x)


# -- the expert source, re-run ------------------------------------------------------------------
@dataclass(frozen=True)
class ExpertSource:
    """What drove an expert dataset, in a form that can be re-run deterministically."""

    kind: str
    """"scripted" or "checkpoint"."""
    speed_scale: float = 1.0
    """Scripted driver's target-speed multiplier (part of the driver's identity)."""
    path: str = ""
    """Policy checkpoint (kind "checkpoint")."""

    @property
    def name(self) -> str:
        if self.kind == "scripted":
            return f"scripted(speed_scale={self.speed_scale:g})"
        return f"checkpoint({self.path}, deterministic)"

    @classmethod
    def from_policy_arg(cls, policy: str, speed_scale: float = 1.0) -> ExpertSource:
        """From ``mixgail collect --policy``: ``scripted`` or a checkpoint path."""
        if policy == "scripted":
            return cls("scripted", speed_scale=float(speed_scale))
        return cls("checkpoint", path=str(policy))


_SCRIPTED = re.compile(r"^scripted\(noise=[^,]*, speed_scale=([^)]*)\)$")
_CHECKPOINT = re.compile(r"^checkpoint\((.*), env_steps=")


def source_from_record(recorded: str) -> ExpertSource | None:
    """Parse an episode's recorded ``source`` string (written by :mod:`mixgail.data.collect`);
    None when it does not name something that can be re-run."""
    if m := _SCRIPTED.match(recorded):
        try:
            return ExpertSource("scripted", speed_scale=float(m.group(1)))
        except ValueError:
            return None
    if m := _CHECKPOINT.match(recorded):
        return ExpertSource("checkpoint", path=m.group(1))
    return None
