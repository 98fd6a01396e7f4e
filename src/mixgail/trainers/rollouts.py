"""Where the adversarial loop's rollouts come from: its own vector env, or rollout workers.

:class:`OwnEnv` (``rollout_workers = 0``, the default) steps the run's vector env in the
learner's process, exactly as the loop always has. :class:`Workers` (``rollout_workers = N``)
splits the sub-envs over N worker processes or Ray actors (:mod:`mixgail.data.workers`,
:mod:`mixgail.data.worker_pool`), sends them the current weights every iteration and puts their
batches side by side in worker order.

Both give the loop the same thing: one time-major batch ``(T, num_envs, ...)`` per iteration,
after which the policy's normaliser has merged that batch's observations (rows in the order
``t * num_envs + b``), and the same checkpoint calls. Their checkpoint entries differ:
``rollout`` and ``env_state`` for the own env (the format checkpoints have always had), one
``rollout_workers`` entry per worker otherwise.

Envs without snapshots (``has_env_state`` false) cannot be saved mid-episode. A run that
resumes exactly ends their episodes at every checkpoint instead: the run driver calls
:meth:`end_episodes_after_next_collect` before the iteration that ends with a checkpoint, and
that collect marks every episode still running at its last step as truncated (GAE then
bootstraps from ``next_obs``) and resets the env with :func:`checkpoint_reset_seed` -- in the
uninterrupted and in the resumed run alike, so ``--resume`` continues exactly.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import torch

from mixgail.data.buffer import RolloutBatch, concatenate_envs
from mixgail.data.rollout import RolloutState, collect_rollout
from mixgail.data.worker_pool import make_worker_pool
from mixgail.data.workers import WorkerSpec, split_envs
from mixgail.envs.make import EnvSource, make_vec_env
from mixgail.errors import MixgailError
from mixgail.nets.policy import Policy

RESET_SEED_STRIDE = 7919
"""The env reset at (or, without cut episodes, on resuming from) the checkpoint of iteration i
uses seed ``seed + RESET_SEED_STRIDE * i``."""


def checkpoint_reset_seed(seed: int, iteration: int) -> int:
    """The seed the envs are reset with at the checkpoint that ends ``iteration``."""
    return int(seed) + RESET_SEED_STRIDE * int(iteration)


class _EpisodeCut:
    """The checkpoint-time episode cut shared by both rollout sources (see the module docstring)."""

    _cut_seed: int | None = None

    def end_episodes_after_next_collect(self, seed: int) -> None:
        """The next :meth:`collect` truncates every unfinished episode at its last step and then
        resets the env with ``seed`` (the sampling generator and the step count carry on)."""
        self._cut_seed = int(seed)

    def _cut_episodes(self, batch: RolloutBatch) -> None:
        if self._cut_seed is None:
            return
        batch.truncated[-1] |= ~batch.terminated[-1]
        seed, self._cut_seed = self._cut_seed, None
        self.restart(seed)

    def restart(self, seed: int) -> None:
        raise NotImplementedError


class OwnEnv(_EpisodeCut):
    """The learner's own vector env of ``num_envs`` sub-envs."""

    def __init__(self, source: EnvSource, num_envs: int, env_kwargs: dict[str, Any]) -> None:
        self.env = make_vec_env(source, num_envs, **env_kwargs)
        self.single_observation_space = self.env.single_observation_space
        self.single_action_space = self.env.single_action_space
        self.spec = getattr(self.env, "spec", None)
        self.state: RolloutState | None = None

    def start(self, seed: int, policy: Policy) -> None:
        """Reset the env (sub-env i with ``seed + i``) and seed the sampling generator with ``seed``."""
        self.state = RolloutState.start(self.env, seed=seed)

    @property
    def has_env_state(self) -> bool:
        return hasattr(self.env, "get_state") and hasattr(self.env, "set_state")

    def collect(self, policy: Policy, num_steps: int) -> tuple[RolloutBatch, dict[str, float]]:
        """T = ``num_steps`` steps of every sub-env; the normaliser is updated after them."""
        assert self.state is not None
        batch = collect_rollout(self.env, policy, num_steps, self.state)
        self._cut_episodes(batch)
        return batch, {}

    def restart(self, seed: int) -> None:
        """Reset the env with ``seed``; the sampling generator and the step count carry on."""
        assert self.state is not None
        generator, env_steps = self.state.generator, self.state.env_steps
        self.state = RolloutState.start(self.env, seed=seed, generator=generator)
        self.state.env_steps = env_steps

    def state_dict(self) -> dict[str, Any]:
        assert self.state is not None
        return {
            "rollout": {
                "obs": torch.tensor(self.state.obs, dtype=torch.float32),
                "episode_return": torch.as_tensor(self.state.episode_return),
                "episode_length": torch.as_tensor(self.state.episode_length),
                "generator": self.state.generator.get_state() if self.state.generator is not None else None,
                "env_steps": self.state.env_steps,
            },
            "env_state": self.env.get_state() if self.has_env_state else None,
        }

    def load_state_dict(self, state: dict[str, Any], reset_seed: int) -> None:
        """Restore :meth:`state_dict`; an env without a snapshot is reset with ``reset_seed``.

        A run that cuts episodes at checkpoints reset its env with that seed at the
        checkpoint, so the same reset continues it exactly. In a run that does not (expert
        runs), the saved episodes cannot continue: they start again from that reset, with the
        sampling generator and step count restored. ``state["rollout"]`` may then lack the
        episode entries (``obs``, ...): expert ``state.pt`` files from before the run driver
        hold only ``rollout_generator`` and ``env_steps``, which the expert trainer passes here.
        """
        assert self.state is not None
        roll = state["rollout"]
        if state.get("env_state") is not None:
            if not self.has_env_state:
                raise MixgailError("the checkpoint holds an env state but this env cannot restore one")
            self.env.set_state(state["env_state"])
            self.state.obs = roll["obs"].numpy().copy()
            self.state.episode_return = roll["episode_return"].numpy().copy()
            self.state.episode_length = roll["episode_length"].numpy().copy()
        elif "obs" in roll:  # the env was reset at the checkpoint; do the same reset again
            self.env.reset(seed=reset_seed)
            self.state.obs = roll["obs"].numpy().copy()
            self.state.episode_return = roll["episode_return"].numpy().copy()
            self.state.episode_length = roll["episode_length"].numpy().copy()
        else:  # episodes were not cut at the checkpoint: they start again
            self.state = RolloutState.start(self.env, seed=reset_seed, generator=self.state.generator)
        if roll["generator"] is not None and self.state.generator is not None:
            self.state.generator.set_state(roll["generator"])
        self.state.env_steps = int(roll["env_steps"])

    def close(self) -> None:
        self.env.close()


class Workers(_EpisodeCut):
    """``workers`` rollout workers on ``backend``, the sub-envs split by :func:`split_envs`.

    Worker w steps sub-envs ``first_w .. first_w + B_w - 1`` of the run; their batches are
    concatenated in worker order, so the learner sees the columns of its own env. The
    normaliser's statistics are merged in the learner only, from that concatenated batch, and
    travel to the workers with the next weights: exact, and the same as the own env's update.
    """

    def __init__(self, source: EnvSource, num_envs: int, env_kwargs: dict[str, Any], seed: int,
                 workers: int, backend: str, address: str | None = None) -> None:
        specs = [
            WorkerSpec(index=w, env=source, num_envs=count, first_env=first, seed=seed, env_kwargs=env_kwargs)
            for w, (first, count) in enumerate(split_envs(num_envs, workers))
        ]
        self.num_envs = num_envs
        self.pool = make_worker_pool(specs, backend, address)
        try:
            self.single_observation_space, self.single_action_space = self.pool.spaces
            self.spec = gym.spec(source) if isinstance(source, str) else None
            self.has_env_state = all(self.pool.call("has_env_state"))
        except BaseException:
            self.pool.close()
            raise

    def start(self, seed: int, policy: Policy) -> None:
        """Give every worker its copy of the policy (the workers reset their envs when they started)."""
        self.pool.call("set_policy", policy.config())

    def collect(self, policy: Policy, num_steps: int) -> tuple[RolloutBatch, dict[str, float]]:
        """Broadcast the weights, collect T = ``num_steps`` steps on every worker, concatenate.

        Returns:
            The batch ``(T, num_envs, ...)`` and ``time/workers_s``, the slowest worker's own
            rollout time (the rest of the rollout phase is transport and concatenation).
        """
        results = self.pool.call("collect", policy.state_dict(), num_steps)
        batch = concatenate_envs([b for b, _ in results])
        # Exactly the own env's update: the same rows in the same order, once per iteration.
        policy.normalizer.update(batch.obs.reshape(-1, batch.obs.shape[-1]))
        self._cut_episodes(batch)
        return batch, {"time/workers_s": float(np.max([seconds for _, seconds in results]))}

    def restart(self, seed: int) -> None:
        self.pool.call("restart", seed)

    def state_dict(self) -> dict[str, Any]:
        return {"rollout_workers": self.pool.call("get_state")}

    def load_state_dict(self, state: dict[str, Any], reset_seed: int) -> None:
        saved = state.get("rollout_workers")
        if not isinstance(saved, list) or len(saved) != self.pool.num_workers:
            count = len(saved) if isinstance(saved, list) else 0
            raise MixgailError(f"the checkpoint holds the state of {count} rollout workers, this run has "
                               f"{self.pool.num_workers}")
        self.pool.call_each("set_state", [(s,) for s in saved])

    def close(self) -> None:
        self.pool.close()


Rollouts = OwnEnv | Workers


def make_rollouts(source: EnvSource, num_envs: int, env_kwargs: dict[str, Any], seed: int, workers: int,
                  backend: str, address: str | None = None) -> Rollouts:
    """:class:`OwnEnv` for ``workers == 0``, else :class:`Workers`."""
    if workers == 0:
        if address:
            raise MixgailError("a Ray address applies to rollout workers only (--rollout-workers N --backend ray)")
        return OwnEnv(source, num_envs, env_kwargs)
    return Workers(source, num_envs, env_kwargs, seed, workers, backend, address)
