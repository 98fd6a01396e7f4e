"""Evaluation on the true reward, under one protocol per env (docs/evaluation.md).

The protocol: every evaluation of every run, seed and method on an env plays the same fixed
list of episodes, one per reset seed in :attr:`EvalProtocol.seeds` (``EVAL_SEED``,
``EVAL_SEED + 1``, ...), independent of the training ``--seed``. Policies act with their mean
action and a frozen normaliser, in an env instance of their own. Curves then differ by
policy, not by the luck of the start states, and scores from different runs can be compared
and pooled. The same protocol scores the expert and a random policy once per dataset
(:func:`measure_score_reference`, recorded as a
:class:`mixgail.data.score_reference.ScoreReference`), which fixes the score scale.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np

from mixgail.data.score_reference import ExpertSource, ScoreReference
from mixgail.envs.make import EnvSource, check_env_source, make_vec_env, resolve_env_id
from mixgail.envs.profiles import ProfileTable, env_profile
from mixgail.errors import MixgailError

# The rollout and the policy import torch, which takes seconds; run_episodes imports the
# rollout when it runs, so that the configs that read EVAL_SEED (ExpertConfig) and with them
# the CLI's --help stay free of it.
if TYPE_CHECKING:
    from mixgail.data.rollout import Driver
    from mixgail.nets.policy import Policy

EVAL_SEED = 1_000_000
"""First evaluation reset seed; far above the training seeds (0..), the data-collection seeds
(1000, 2000, 3000 + sub-env index) and the conditional-eta initial states (seed + 50,000)."""
DEFAULT_EVAL_EPISODES = 10
"""Episodes per evaluation on every env (the issue's floor; ``--eval-episodes`` overrides)."""
MAX_EVAL_BATCH = ProfileTable("max_eval_batch")
"""Most sub-envs stepped at once during an evaluation, per env (a view of the profiles'
``max_eval_batch``; Torcs-v0: each sub-env is a simulator process)."""
DEFAULT_EVAL_BATCH = 16
"""Sub-envs per evaluation batch on an env whose profile sets none."""


@dataclass(frozen=True)
class EvalProtocol:
    """The fixed evaluation episodes of an env: one episode per reset seed."""

    env_id: str
    episodes: int = DEFAULT_EVAL_EPISODES
    first_seed: int = EVAL_SEED

    def __post_init__(self) -> None:
        if not isinstance(self.episodes, (int, np.integer)) or isinstance(self.episodes, bool) or self.episodes < 1:
            raise MixgailError(f"--eval-episodes must be >= 1, got {self.episodes}")

    @property
    def seeds(self) -> tuple[int, ...]:
        """(episodes,) reset seeds, one per evaluation episode."""
        return tuple(range(self.first_seed, self.first_seed + int(self.episodes)))


def eval_protocol(env_id: str, episodes: int | None = None, first_seed: int = EVAL_SEED) -> EvalProtocol:
    """The protocol of ``env_id`` (any alias of a registered id gives the same one); ``first_seed``:
    another block of reset seeds (a test stage's, mixgail/experiments/stage.py)."""
    return EvalProtocol(resolve_env_id(env_id), DEFAULT_EVAL_EPISODES if episodes is None else episodes, first_seed)


def run_episodes(
    env_id: EnvSource,
    make_driver: Callable[[gym.vector.VectorEnv], Driver],
    seeds: Sequence[int],
    env_kwargs: dict[str, Any] | None = None,
    policy: Policy | None = None,
    max_batch: int | None = None,
    max_steps: int = 10_000_000,
) -> dict[str, Any]:
    """Play one episode from each reset seed in ``seeds`` and report true-reward statistics.

    Seeds are played in batches of consecutive seeds on a vector env (sub-env i of a batch
    starting at seed s is reset with s + i, the Gymnasium rule), one episode per sub-env; a
    sub-env's later episodes are not counted, so short episodes are not favoured.

    Args:
        env_id: a registered id, or a callable that makes one env (``mixgail.envs.make.EnvSource``).
        make_driver: given the batch's vector env, returns the driver, raw observations
            (B, D) -> env-scale actions (B, A).
        policy: passed to the rollout only for its normaliser (not updated) when the driver
            acts through it; None for drivers that need none.
        max_batch: sub-envs per batch (default: the env's ``max_eval_batch``, else
            :data:`DEFAULT_EVAL_BATCH`).

    Returns:
        ``return_mean``, ``return_std``, ``length_mean``, ``episodes``, ``returns`` and
        ``lengths`` (lists in seed order) and, for every numeric key the env reports in its
        final-step info (e.g. ``progress``, ``crashed``), ``<key>_mean``; ``crash_rate`` when
        ``crashed`` is reported.
    """
    from mixgail.data.rollout import RolloutState, collect_rollout

    seeds = [int(s) for s in seeds]
    if not seeds:
        raise MixgailError("evaluation needs at least one episode")
    env_id = check_env_source(env_id)
    profiled = env_profile(env_id).max_eval_batch if isinstance(env_id, str) else None
    batch_size = int(max_batch or profiled or DEFAULT_EVAL_BATCH)
    returns: dict[int, float] = {}
    lengths: dict[int, int] = {}
    infos: dict[str, dict[int, float]] = {}
    steps = 0
    for chunk in _consecutive_runs(seeds, batch_size):
        env = make_vec_env(env_id, len(chunk), **(env_kwargs or {}))
        try:
            driver = make_driver(env)
            state = RolloutState.start(env, seed=chunk[0])
            pending = set(range(len(chunk)))
            while pending:
                if steps >= max_steps:
                    raise MixgailError(f"evaluation did not finish {len(seeds)} episodes in {max_steps} env steps")
                batch = collect_rollout(env, policy, 64, state, driver=driver, update_normalizer=False)
                steps += batch.size
                for e, env_index in enumerate(batch.episode_env_index):
                    env_index = int(env_index)
                    if env_index not in pending:
                        continue
                    pending.discard(env_index)
                    seed = chunk[env_index]
                    returns[seed] = float(batch.episode_returns[e])
                    lengths[seed] = int(batch.episode_lengths[e])
                    for key, values in batch.episode_info.items():
                        infos.setdefault(key, {})[seed] = float(values[e])
        finally:
            env.close()

    ordered = [returns[s] for s in seeds]
    result: dict[str, Any] = {
        "return_mean": float(np.mean(ordered)),
        "return_std": float(np.std(ordered)),
        "length_mean": float(np.mean([lengths[s] for s in seeds])),
        "episodes": len(seeds),
        "returns": ordered,
        "lengths": [lengths[s] for s in seeds],
    }
    for key, by_seed in infos.items():
        values = [by_seed[s] for s in seeds if s in by_seed]
        result[f"{key}_mean"] = float(np.nanmean(values)) if values and not np.all(np.isnan(values)) else float("nan")
    if "crashed" in infos:
        result["crash_rate"] = result["crashed_mean"]
    return result


def _consecutive_runs(seeds: list[int], size: int) -> list[list[int]]:
    """Split ``seeds`` into runs of consecutive integers of at most ``size`` each."""
    runs: list[list[int]] = []
    for seed in seeds:
        if runs and len(runs[-1]) < size and seed == runs[-1][-1] + 1:
            runs[-1].append(seed)
        else:
            runs.append([seed])
    return runs


def evaluate(
    env_id: EnvSource,
    policy: Policy,
    protocol: EvalProtocol | Sequence[int],
    env_kwargs: dict[str, Any] | None = None,
    max_batch: int | None = None,
) -> dict[str, Any]:
    """Score ``policy`` (mean action, frozen normaliser) on the protocol's episodes.

    ``protocol`` is an :class:`EvalProtocol` or an explicit list of reset seeds. See
    :func:`run_episodes` for what is returned.
    """
    seeds = protocol.seeds if isinstance(protocol, EvalProtocol) else tuple(protocol)

    def make_driver(env: gym.vector.VectorEnv) -> Driver:
        return lambda obs: policy.act(obs, deterministic=True)

    return run_episodes(env_id, make_driver, seeds, env_kwargs, policy=policy, max_batch=max_batch)


def random_driver(seed: int = EVAL_SEED) -> Callable[[gym.vector.VectorEnv], Driver]:
    """A driver factory for uniformly random actions within the env's bounds (seeded, so a
    random policy's return under a protocol is reproducible)."""
    rng = np.random.default_rng(seed)

    def make_driver(env: gym.vector.VectorEnv) -> Driver:
        low, high = env.single_action_space.low, env.single_action_space.high
        if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high))):
            raise MixgailError("a random policy needs an action space with finite bounds")
        return lambda obs: rng.uniform(low, high, size=(len(obs), len(low))).astype(np.float32)

    return make_driver


# -- the score reference of an expert dataset (mixgail.data.score_reference) -----------------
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
