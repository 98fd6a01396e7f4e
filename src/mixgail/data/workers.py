"""Rollout workers: a share of the sub-envs and a copy of the policy, in another process.

A training run with ``rollout_workers = N`` (``mixgail train --rollout-workers N``) splits its
``num_envs`` sub-envs over N workers (:func:`split_envs`). Each worker holds a batched env of its
share, a copy of the policy and its own :class:`~mixgail.data.rollout.RolloutState`; every
iteration the learner sends the current weights (the normaliser's statistics included), every
worker runs :func:`~mixgail.data.rollout.collect_rollout` on its share, and the learner puts the
batches side by side in worker order (:func:`~mixgail.data.buffer.concatenate_envs`). That is
synchronous on-policy training, as with the learner's own env: every action of an iteration
comes from the same weights.

What a worker computes depends only on its :class:`WorkerSpec` (the run's seed, its sub-envs)
and the weights it is sent, never on where or when it runs, so a run gives the same result
with local processes and with Ray actors on any machines (docs/scaling.md):

- its sub-envs are sub-envs ``first_env .. first_env + num_envs - 1`` of the run: a reset with
  seed s seeds sub-env i of the run with ``s + i`` (the library's batched-env convention), so
  the env streams are those of the learner's own env;
- its sampling generator is seeded by :func:`sampling_seed` (worker 0 takes the run's seed,
  which the learner's own rollout uses too: one worker reproduces the default run exactly);
- it never updates the normaliser: the learner does, from the concatenated batch
  (``update_normalizer=False`` here).

This module is the worker's side only; :mod:`mixgail.data.worker_pool` starts workers (local
processes or Ray actors) and carries the calls.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from mixgail.data.buffer import RolloutBatch
from mixgail.data.rollout import RolloutState, collect_rollout
from mixgail.envs.make import EnvSource, make_vec_env
from mixgail.errors import MixgailError
from mixgail.nets.policy import Policy


def split_envs(num_envs: int, workers: int) -> list[tuple[int, int]]:
    """``(first_env, count)`` of each worker's share of ``num_envs`` sub-envs.

    Contiguous and as even as possible, like ``numpy.array_split``: the first
    ``num_envs % workers`` workers take one sub-env more. Each worker needs at least one.

    Raises:
        MixgailError: ``workers < 1`` or more workers than sub-envs (one line).
    """
    if workers < 1:
        raise MixgailError(f"rollout-workers must be >= 1, got {workers}")
    if workers > num_envs:
        raise MixgailError(
            f"rollout-workers {workers} exceeds num-envs {num_envs}: each worker steps at least one "
            f"sub-env (the {num_envs} split over the workers); use at most {num_envs} workers or more envs"
        )
    base, extra = divmod(num_envs, workers)
    shares, first = [], 0
    for w in range(workers):
        count = base + (1 if w < extra else 0)
        shares.append((first, count))
        first += count
    return shares


def sampling_seed(seed: int, worker: int) -> int:
    """The seed of worker ``worker``'s action-sampling generator.

    Worker 0 takes ``seed`` itself: the learner's own rollout seeds its generator so, which
    makes one worker reproduce the default run bit for bit. The others take a value from
    numpy's SeedSequence keyed by ``(seed, worker)``: streams independent of each other and of
    the run's ``seed + k`` generators (discriminator, critics), which ``seed + worker`` would
    repeat.
    """
    if worker == 0:
        return int(seed)
    sequence = np.random.SeedSequence(entropy=int(seed) % 2**64, spawn_key=(int(worker),))
    return int(sequence.generate_state(1, np.uint64)[0] >> np.uint64(1))  # < 2**63: a torch seed


@dataclass(frozen=True)
class WorkerSpec:
    """What one rollout worker builds (plain values: it travels to a process or an actor)."""

    index: int
    """w: the worker's place in the learner's batch (its columns come after those of 0..w-1)."""
    env: EnvSource
    """The run's env id, or a picklable callable that makes one env."""
    num_envs: int
    """B_w: the worker's sub-envs."""
    first_env: int
    """The run's index of the worker's first sub-env (sub-env i of the run is reset with seed s + i)."""
    seed: int
    """The run's seed."""
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    """Keyword arguments of the env constructor (env ids only)."""

    def reset_seed(self, seed: int) -> int:
        """The seed this worker's env gets when the run's env would be reset with ``seed``."""
        return int(seed) + self.first_env


class RolloutWorker:
    """One worker (see the module docstring): build with a spec, then :meth:`start`.

    The same class runs in a spawned process (:class:`~mixgail.data.worker_pool.LocalWorkerPool`)
    and as a Ray actor (:class:`~mixgail.data.worker_pool.RayWorkerPool`); every method takes and
    returns plain values (numpy arrays, tensors, dicts), so either transport can carry them.
    """

    def __init__(self, spec: WorkerSpec) -> None:
        self.spec = spec
        self.env: gym.vector.VectorEnv | None = None
        self.policy: Policy | None = None
        self.state: RolloutState | None = None
        self._reset_seed = spec.reset_seed(spec.seed)

    def where(self) -> tuple[str, int]:
        """(machine, pid): the pools number the workers of each machine to give them CPUs."""
        import socket

        return socket.gethostname(), os.getpid()

    def start(self, cpu_slot: int | None = None) -> tuple[gym.Space, gym.Space]:
        """Pin to a CPU, build the env and reset it; returns the single observation and action spaces.

        ``cpu_slot`` k pins this process to the k-th CPU it may use (modulo their number), before
        the env exists, so that simulator processes the env starts (TORCS) inherit that CPU and
        share it with their controller, the placement that keeps TORCS fast
        (:mod:`mixgail.envs.torcs.placement`). None leaves the affinity alone.
        """
        # One torch thread per worker: the workers already fill the cores, and a policy forward
        # on a few sub-envs gains nothing from more.
        torch.set_num_threads(1)
        if cpu_slot is not None and hasattr(os, "sched_setaffinity"):
            from mixgail.envs.torcs.placement import allowed_cpus

            cpus = allowed_cpus()
            os.sched_setaffinity(0, {cpus[cpu_slot % len(cpus)]})
        spec = self.spec
        self.env = make_vec_env(spec.env, spec.num_envs, **spec.env_kwargs)
        self.state = RolloutState.start(
            self.env, seed=self._reset_seed,
            generator=torch.Generator().manual_seed(sampling_seed(spec.seed, spec.index)),
        )
        return self.env.single_observation_space, self.env.single_action_space

    def set_policy(self, config: dict[str, Any]) -> None:
        """Build the local copy of the policy from :meth:`Policy.config` (weights come with each collect)."""
        self.policy = Policy(**config)

    def collect(self, weights: dict[str, Any], num_steps: int) -> tuple[RolloutBatch, float]:
        """Load ``weights`` (the policy's state dict) and step the env ``num_steps`` times.

        Returns:
            The batch, time-major ``(T, B_w, ...)``, and the seconds the rollout itself took
            (the learner logs the slowest worker's as ``time/workers_s``).
        """
        if self.env is None or self.policy is None or self.state is None:
            raise RuntimeError("RolloutWorker: start() and set_policy() come before collect()")
        self.policy.load_state_dict(weights)
        started = time.perf_counter()
        # The normaliser stays as sent: the learner merges the statistics of the whole batch.
        batch = collect_rollout(self.env, self.policy, num_steps, self.state, update_normalizer=False)
        return batch, time.perf_counter() - started

    def restart(self, seed: int) -> None:
        """Reset the env as the run's env would be reset with ``seed`` (checkpoints of envs
        without snapshots); the sampling generator and the step count carry on."""
        assert self.env is not None and self.state is not None
        self._reset_seed = self.spec.reset_seed(seed)
        generator, env_steps = self.state.generator, self.state.env_steps
        self.state = RolloutState.start(self.env, seed=self._reset_seed, generator=generator)
        self.state.env_steps = env_steps

    @property
    def _env_has_state(self) -> bool:
        return hasattr(self.env, "get_state") and hasattr(self.env, "set_state")

    def has_env_state(self) -> bool:
        """Whether the env can snapshot itself (else the run resets it at every checkpoint)."""
        return self._env_has_state

    def get_state(self) -> dict[str, Any]:
        """Everything the next collect depends on besides the weights (checkpoint-safe values)."""
        assert self.state is not None and self.state.generator is not None
        return {
            "obs": torch.tensor(self.state.obs),
            "episode_return": torch.as_tensor(self.state.episode_return),
            "episode_length": torch.as_tensor(self.state.episode_length),
            "generator": self.state.generator.get_state(),
            "env_steps": int(self.state.env_steps),
            "env_state": self.env.get_state() if self._env_has_state else None,
            # An env without snapshots is reset with this seed again on resume, as the run
            # reset it at the checkpoint.
            "reset_seed": int(self._reset_seed),
        }

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore :meth:`get_state`: the next collect continues exactly."""
        assert self.env is not None and self.state is not None and self.state.generator is not None
        if state["env_state"] is not None:
            if not self._env_has_state:
                raise MixgailError("the checkpoint holds an env state but this env cannot restore one")
            self.env.set_state(state["env_state"])
        else:
            self._reset_seed = int(state["reset_seed"])
            self.env.reset(seed=self._reset_seed)
        obs = state["obs"].numpy()
        if obs.shape != self.state.obs.shape:
            raise MixgailError(f"rollout worker {self.spec.index}: the checkpoint holds obs of shape "
                               f"{tuple(obs.shape)}, this worker steps {self.state.obs.shape}")
        self.state.obs = obs.copy()
        self.state.episode_return = state["episode_return"].numpy().copy()
        self.state.episode_length = state["episode_length"].numpy().copy()
        self.state.generator.set_state(state["generator"])
        self.state.env_steps = int(state["env_steps"])

    def close(self) -> None:
        """Close the env (its simulator processes and their folders, for TORCS)."""
        if self.env is not None:
            env, self.env = self.env, None
            env.close()
