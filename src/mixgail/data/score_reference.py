"""The score scale of an expert dataset: R_expert and R_random under the env's evaluation protocol.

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
``mixgail.score_reference`` and is copied into each run's ``config.json``.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from mixgail.errors import MixgailError

if TYPE_CHECKING:  # kept light: datasets load without torch or the envs
    import gymnasium as gym

    from mixgail.data.rollout import Driver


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


def measure_score_reference(
    env_id: str,
    source: ExpertSource,
    eval_seeds: tuple[int, ...],
    env_kwargs: dict[str, Any] | None = None,
) -> ScoreReference:
    """Re-run ``source`` deterministically and a random policy on ``eval_seeds``."""
    make_driver, policy = _expert_driver(env_id, source)
    return reference_from_driver(env_id, make_driver, source.name, eval_seeds, env_kwargs, policy)


def reference_from_driver(
    env_id: str,
    make_driver: Callable[[gym.vector.VectorEnv], Driver],
    source: str,
    eval_seeds: tuple[int, ...],
    env_kwargs: dict[str, Any] | None = None,
    policy: Any = None,
) -> ScoreReference:
    """The reference of any expert driver (``make_driver(env) -> driver``; a ``policy`` whose
    normaliser the driver uses goes to the rollout), named ``source``."""
    from mixgail.evaluation import random_driver, run_episodes

    expert = run_episodes(env_id, make_driver, eval_seeds, env_kwargs, policy=policy)
    random = run_episodes(env_id, random_driver(), eval_seeds, env_kwargs)
    return ScoreReference(
        expert_return=float(expert["return_mean"]),
        random_return=float(random["return_mean"]),
        eval_seeds=tuple(int(s) for s in eval_seeds),
        source=source,
        expert_returns=tuple(float(r) for r in expert["returns"]),
        random_returns=tuple(float(r) for r in random["returns"]),
    )


def _expert_driver(env_id: str, source: ExpertSource) -> tuple[Callable[[gym.vector.VectorEnv], Driver], Any]:
    if source.kind == "scripted":
        from mixgail.envs.scripted import make_scripted_driver

        return (lambda env: make_scripted_driver(env, noise=0.0, speed_scale=source.speed_scale, seed=0)), None
    from mixgail.nets.policy import Policy

    path = Path(source.path)
    if not path.is_file():
        raise MixgailError(f"the expert source {path} does not exist; cannot re-run it for the score reference")
    policy = Policy.load(path, env_id=env_id)
    return (lambda env: (lambda obs: policy.act(np.asarray(obs, np.float32), deterministic=True))), policy
