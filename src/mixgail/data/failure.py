"""Which finished episodes are failures: the rule behind "crashed" in every dataset.

An episode that was *truncated* (the time limit, a cut) never failed. Of the *terminated* ones:

1. A user-named info key (``--crash-key KEY``): failed when the final step's ``info[KEY]`` is
   truthy (> 0), whatever the env says otherwise.
2. A return threshold (``--crash-below R``): failed when the return is below R.
3. The env's own crash flag, where its final-step info reports one (``collision``,
   ``collisions``, ``crashed``: the built-in simulators).
4. An env that **fails by terminating** (its profile's ``failure = "termination"``: the
   Gymnasium MuJoCo tasks end an episode only when the body is unhealthy, i.e. fell).
5. Otherwise the failure mode is unknown, and a termination may be a success (a landing, a
   car at the flag): it failed when its return is below the midpoint between a random policy's
   and the expert's return on the evaluation episodes (scaled performance 0.5, the score
   scale of docs/evaluation.md), where that reference is known; with no reference, any
   termination counts (the rule before references, and the only one left).

The midpoint is the bar the reports use for "learned" (mixgail/experiments/report.py's
``LEARNED``): a termination at least half-way from random to the expert is treated as the task
done, one below it as the task failed. docs/datasets.md, "Failures", gives the measurements
behind the rule (MountainCarContinuous-v0).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mixgail.data.demonstrations import CRASH_INFO_KEYS
from mixgail.errors import MixgailError

SUCCESS_FRACTION = 0.5
"""Rule 5's bar, as scaled performance: a termination scoring below it failed."""


@dataclass(frozen=True)
class FailureRule:
    """Decides whether a finished episode failed (module docstring, rules 1-5)."""

    info_key: str | None = None
    """Rule 1: the final-step info key that marks a failure (None: not used)."""
    below_return: float | None = None
    """Rule 2: a terminated episode with a return below this failed (None: not used)."""
    terminations_fail: bool = False
    """Rule 4: every termination is a failure (the env profile says so)."""
    reference_return: float | None = None
    """Rule 5: a termination with a return below this failed, for an env whose failure mode is
    unknown (None: no reference known, so any termination counts)."""

    def __post_init__(self) -> None:
        if self.info_key is not None and not (isinstance(self.info_key, str) and self.info_key):
            raise MixgailError(f"--crash-key must be an info key (a non-empty name), got {self.info_key!r}")
        for name in ("below_return", "reference_return"):
            value = getattr(self, name)
            if value is not None and not np.isfinite(value):
                option = "--crash-below" if name == "below_return" else "the expert's reference return"
                raise MixgailError(f"{option} must be a finite number, got {value}")

    @classmethod
    def for_env(cls, env_id: str, info_key: str | None = None, below_return: float | None = None,
                reference: object | None = None) -> FailureRule:
        """The rule for ``env_id``: the user's key or threshold, its profile's failure mode, and
        for rule 5 the midpoint of ``reference`` (a :class:`~mixgail.data.score_reference.ScoreReference`,
        or None)."""
        from mixgail.envs.profiles import env_profile

        if info_key is not None and below_return is not None:
            raise MixgailError("--crash-key and --crash-below are two failure rules: choose one")
        midpoint = None
        if reference is not None:
            expert, random = float(reference.expert_return), float(reference.random_return)
            midpoint = random + SUCCESS_FRACTION * (expert - random)
        return cls(info_key=info_key, below_return=below_return,
                   terminations_fail=env_profile(env_id).failure == "termination", reference_return=midpoint)

    def failed(self, terminated: bool, episode_return: float, info: dict[str, np.ndarray], index: int) -> bool:
        """Whether the episode that ended at ``info``'s entry ``index`` failed (``info``: the
        rollout's per-episode final-step info, arrays over the finished episodes, NaN where an
        episode's info lacked the key)."""
        if not terminated:
            return False
        if self.info_key is not None:
            values = info.get(self.info_key)
            return values is not None and bool(np.isfinite(values[index]) and values[index] > 0)
        if self.below_return is not None:
            return episode_return < self.below_return
        flags = [info[key][index] for key in CRASH_INFO_KEYS if key in info and np.isfinite(info[key][index])]
        if flags:
            return any(value > 0 for value in flags)
        return self.failed_without_flag(terminated, episode_return)

    def failed_without_flag(self, terminated: bool, episode_return: float) -> bool:
        """Rules 4 and 5 alone: for an episode whose env reported no crash flag (e.g. an
        evaluation's summary, which keeps only lengths and returns)."""
        if not terminated:
            return False
        if self.terminations_fail or self.reference_return is None:
            return True
        return episode_return < self.reference_return

    def describe(self) -> str:
        """The rule in words, for messages and dataset metadata."""
        if self.info_key is not None:
            return f"a termination with info[{self.info_key!r}] set"
        if self.below_return is not None:
            return f"a termination with return < {self.below_return:g}"
        if self.terminations_fail:
            return "the env's crash flag, else any termination (the env fails by terminating)"
        if self.reference_return is None:
            return "the env's crash flag, else any termination (no expert reference known)"
        return (f"the env's crash flag, else a termination with return < {self.reference_return:.6g} "
                "(half-way from random to the expert)")
