"""The rollout batch: what one call of :func:`mixgail.data.rollout.collect_rollout` returns.

Arrays are numpy, time-major ``(T, B, ...)`` with T steps per env and B envs, float32 for
observations, actions and rewards, bool for ``terminated`` / ``truncated``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mixgail.errors import MixgailError


@dataclass
class FlatBatch:
    """A :class:`RolloutBatch` with time and env axes merged: N = T * B rows (row = t * B + b)."""

    obs: np.ndarray
    """(N, D) observations the actions were taken in."""
    actions: np.ndarray
    """(N, A) actor-space actions, unclipped, as sampled."""
    env_actions: np.ndarray
    """(N, A) env-scale actions, clipped, as sent to ``env.step``."""
    log_probs: np.ndarray
    """(N,) behaviour log-probs at sampling time (NaN for non-policy drivers)."""
    rewards: dict[str, np.ndarray]
    """{term: (N,)} reward terms."""
    terminated: np.ndarray
    """(N,) bool."""
    truncated: np.ndarray
    """(N,) bool."""
    next_obs: np.ndarray
    """(N, D) successor observations (final observation where the episode ended)."""


@dataclass
class RolloutBatch:
    """T steps of B envs, time-major.

    ``next_obs[t]`` is ``obs[t + 1]``, except where the episode of env b ended at step t: then
    it is the episode's final observation (``info["final_obs"]``), never the first observation
    of the next episode. That is what lets truncated steps bootstrap correctly and keeps
    anything from leaking across an episode boundary.

    ``rewards`` starts with the env's true reward under ``"env"``; reward terms (``gail``,
    ``cor``, ...) are added by the trainer with :meth:`add_reward`, an explicit step before the
    advantages are computed.

    Episode statistics (``episode_*``) describe the episodes that *finished* during this
    rollout (E of them, in order of finishing); their returns/lengths include steps taken in
    earlier rollouts. ``episode_info`` holds per-episode aggregates of the env's final step
    info (e.g. ``progress``, ``crashed``), NaN where an episode's info lacked the key.
    """

    obs: np.ndarray
    """(T, B, D) observations the actions were taken in."""
    actions: np.ndarray
    """(T, B, A) actor-space actions, unclipped, as sampled (what ``log_probs`` refer to)."""
    env_actions: np.ndarray
    """(T, B, A) env-scale actions, clipped to the bounds: exactly what ``env.step`` got.
    Use these for discriminators and datasets (demonstrations are in env scale)."""
    log_probs: np.ndarray
    """(T, B) behaviour log pi(actions | obs) at sampling time; NaN for non-policy drivers."""
    rewards: dict[str, np.ndarray]
    """{term: (T, B)} float32; ``"env"`` is the true reward."""
    terminated: np.ndarray
    """(T, B) bool: the episode reached a terminal state at step t (no bootstrap)."""
    truncated: np.ndarray
    """(T, B) bool: the episode was cut at step t (time limit; bootstrap from next_obs)."""
    next_obs: np.ndarray
    """(T, B, D) successor observations, final observation substituted at episode ends."""
    episode_returns: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float64))
    """(E,) true (env) returns of the episodes that finished in this rollout."""
    episode_lengths: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    """(E,) their lengths in steps."""
    episode_env_index: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    """(E,) the sub-env each finished episode ran in."""
    episode_info: dict[str, np.ndarray] = field(default_factory=dict)
    """{key: (E,) float64} numeric entries of the final step's info, per finished episode."""
    obs_info: dict[str, np.ndarray] = field(default_factory=dict)
    """{key: (T, B) float64} the info that came with ``obs[t]`` (a reset's at an episode's first
    step), for the ``info_keys`` the rollout was asked to record; NaN where it lacked the key."""
    step_info: dict[str, np.ndarray] = field(default_factory=dict)
    """{key: (T, B) float64} the info step t returned with ``next_obs[t]`` (the final step's
    info at an episode's end), for the same keys."""

    @property
    def num_steps(self) -> int:
        """T."""
        return int(self.obs.shape[0])

    @property
    def num_envs(self) -> int:
        """B."""
        return int(self.obs.shape[1])

    @property
    def size(self) -> int:
        """N = T * B env steps."""
        return self.num_steps * self.num_envs

    @property
    def ended(self) -> np.ndarray:
        """(T, B) bool: terminated or truncated."""
        return self.terminated | self.truncated

    def add_reward(self, name: str, values: np.ndarray) -> None:
        """Add reward term ``name`` with per-step values (T, B) (or (T * B,), row-major)."""
        values = np.asarray(values, dtype=np.float32)
        if values.shape == (self.size,):
            values = values.reshape(self.num_steps, self.num_envs)
        if values.shape != (self.num_steps, self.num_envs):
            raise MixgailError(
                f"reward term {name!r} has shape {values.shape}, expected "
                f"({self.num_steps}, {self.num_envs})"
            )
        self.rewards[name] = values

    def flat(self) -> FlatBatch:
        """Views with time and env merged, (T * B, ...); row t * B + b is step t of env b."""
        n = self.size
        return FlatBatch(
            obs=self.obs.reshape(n, -1),
            actions=self.actions.reshape(n, -1),
            env_actions=self.env_actions.reshape(n, -1),
            log_probs=self.log_probs.reshape(n),
            rewards={k: v.reshape(n) for k, v in self.rewards.items()},
            terminated=self.terminated.reshape(n),
            truncated=self.truncated.reshape(n),
            next_obs=self.next_obs.reshape(n, -1),
        )

    def episode_stats(self, prefix: str = "rollout/") -> dict[str, float]:
        """Mean episode return / length / info aggregates of the finished episodes.

        Keys: ``{prefix}ep_return``, ``{prefix}ep_length``, ``{prefix}episodes`` and
        ``{prefix}ep_<info key>`` (NaN means when no episode finished, so that the columns of a
        progress file stay fixed).
        """
        count = len(self.episode_returns)

        def mean(x: np.ndarray) -> float:
            x = x[~np.isnan(x)] if x.dtype.kind == "f" else x
            return float(np.mean(x)) if len(x) else float("nan")

        stats = {
            f"{prefix}ep_return": mean(self.episode_returns.astype(np.float64)),
            f"{prefix}ep_length": mean(self.episode_lengths.astype(np.float64)),
            f"{prefix}episodes": float(count),
        }
        for key, values in self.episode_info.items():
            stats[f"{prefix}ep_{key}"] = mean(values)
        return stats


def concatenate_envs(batches: list[RolloutBatch]) -> RolloutBatch:
    """Batches of the same T from disjoint sub-envs, side by side: ``(T, B_0 + B_1 + ..., ...)``.

    ``batches[w]`` holds the sub-envs that come after those of ``batches[:w]``, so sub-env b of
    batch w becomes column ``sum(B_0..B_{w-1}) + b``; this is how rollout workers' batches become
    the learner's batch, always in worker order (docs/scaling.md). The finished episodes follow
    the same order (batch 0's in the order they finished, then batch 1's, ...), with
    ``episode_env_index`` shifted to the new columns; an ``episode_info`` key that some batch
    lacks is NaN for that batch's episodes. Arrays are copied: the result owns its memory.

    Raises:
        MixgailError: no batch, different T, reward terms, or recorded info keys.
    """
    if not batches:
        raise MixgailError("concatenate_envs needs at least one batch")
    steps = {b.num_steps for b in batches}
    if len(steps) != 1:
        raise MixgailError(f"batches of different lengths T cannot be put side by side: {sorted(steps)}")
    for name in ("rewards", "obs_info", "step_info"):
        keys = {tuple(sorted(getattr(b, name))) for b in batches}
        if len(keys) != 1:
            raise MixgailError(f"batches with different {name} keys: {sorted(keys)}")
    offsets = np.cumsum([0] + [b.num_envs for b in batches[:-1]])

    def side_by_side(arrays: list[np.ndarray]) -> np.ndarray:
        return np.concatenate(arrays, axis=1)

    def one_after_another(arrays: list[np.ndarray]) -> np.ndarray:
        return np.concatenate(arrays, axis=0)

    info_keys = sorted({k for b in batches for k in b.episode_info})
    return RolloutBatch(
        obs=side_by_side([b.obs for b in batches]),
        actions=side_by_side([b.actions for b in batches]),
        env_actions=side_by_side([b.env_actions for b in batches]),
        log_probs=side_by_side([b.log_probs for b in batches]),
        rewards={k: side_by_side([b.rewards[k] for b in batches]) for k in batches[0].rewards},
        terminated=side_by_side([b.terminated for b in batches]),
        truncated=side_by_side([b.truncated for b in batches]),
        next_obs=side_by_side([b.next_obs for b in batches]),
        episode_returns=one_after_another([b.episode_returns for b in batches]),
        episode_lengths=one_after_another([b.episode_lengths for b in batches]),
        episode_env_index=one_after_another(
            [b.episode_env_index + offset for b, offset in zip(batches, offsets)]
        ).astype(np.int64),
        episode_info={
            k: one_after_another(
                [b.episode_info.get(k, np.full(len(b.episode_returns), np.nan)) for b in batches]
            ).astype(np.float64)
            for k in info_keys
        },
        obs_info={k: side_by_side([b.obs_info[k] for b in batches]) for k in batches[0].obs_info},
        step_info={k: side_by_side([b.step_info[k] for b in batches]) for k in batches[0].step_info},
    )
