"""The expert trainer: PPO or TRPO on the env's true reward.

One iteration (:meth:`ExpertTrainer.iterate`) reads top to bottom: rollout -> reward (true
``env`` reward, scaled) -> advantages (GAE per critic head) -> the optimiser's update (PPO:
actor and critic jointly; TRPO: policy step, then critic fit), built by the optimiser's
``OPTIMIZERS`` entry (:mod:`mixgail.trainers.optimizers`, the adversarial runs' registry too;
:mod:`mixgail.trainers.expert_updates`), so nothing here names an optimiser. Evaluation, checkpoints and the log are the run driver's
(:mod:`mixgail.trainers.driver`). The per-iteration helpers live in
:mod:`mixgail.trainers.common`, shared with the adversarial trainers. The settings,
:class:`ExpertConfig`, live in :mod:`mixgail.trainers.rl_config` (free of torch, for the
CLI's ``--help``).

Outputs in ``out_dir``: ``config.json``, ``progress.csv``, ``tb/`` (TensorBoard),
``checkpoints/policy_<env_steps>.pt`` every ``checkpoint_every`` env steps (starting with the
untrained policy at 0: under-trained checkpoints are where negative demonstrations come
from), ``policy.pt`` (final), ``policy_best.pt`` (the best evaluation's policy, its return in
the metadata) and ``state.pt`` (everything needed to resume).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import torch

from mixgail.data.buffer import RolloutBatch
from mixgail.envs.make import resolve_env_id
from mixgail.evaluation import EvalProtocol
from mixgail.nets.critic import MultiHeadCritic
from mixgail.nets.mlp import activation_by_name
from mixgail.nets.normalizer import ReturnScaler
from mixgail.nets.policy import Policy
from mixgail.seeding import seed_everything
from mixgail.trainers.common import head_advantages, policy_inputs
from mixgail.trainers.driver import (
    Attributes,
    ConfigLearner,
    Evaluation,
    GeneratorState,
    GlobalRNG,
    RolloutsState,
    RunDriver,
    RunPlan,
    StateParts,
    train_or_resume,
)
from mixgail.trainers.optimizers import make_expert_update
from mixgail.trainers.rl_config import ExpertConfig
from mixgail.trainers.rollouts import OwnEnv

STATE_KIND = "expert_state"
STATE_FILE = "state.pt"


# ------------------------------------------------------------------ the trainer
class ExpertTrainer(ConfigLearner):
    """PPO or TRPO on the env's true reward, one iteration at a time; its run (evaluation, log,
    checkpoints, ``policy_best.pt``, resume) is the :class:`~mixgail.trainers.driver.RunDriver`'s.

    Args:
        config: the run's :class:`ExpertConfig` (validated here).
        out_dir: the run directory; None keeps the run in memory.
        progress: a sink given every logged row (None: quiet).

    Resume (``state.pt``, written with every policy checkpoint and at the end) is exact on an
    env with snapshots (the native batched envs: its state and the unfinished episodes travel in
    the checkpoint). Episodes of an env without snapshots are not cut at checkpoints (an
    uninterrupted run stays what it has always been), so a resumed run restarts them, reset
    with seed ``seed + 7919 * iteration``: deterministic given its history, not bit-identical
    to an uninterrupted run. ``state.pt`` files from before the run driver resume that way too.
    Any expert state resumes (``mixgail expert --resume`` checks env, algo and seed first). The
    trainer holds its env until :meth:`close`.
    """

    def __init__(self, config: ExpertConfig, out_dir: str | Path | None = None,
                 progress: Callable[[dict[str, Any]], None] | None = None) -> None:
        config.validate()
        self.config = config
        torch.set_num_threads(config.torch_threads)
        seed_everything(config.seed)
        self.rollouts = OwnEnv(config.env, config.num_envs, config.env_kwargs)
        try:
            self._build(config)
        except BaseException:
            self.rollouts.close()
            raise
        self.out_dir = Path(out_dir) if out_dir is not None else None
        plan = RunPlan(
            kind=STATE_KIND, checkpoint_file=STATE_FILE,
            eval_every=config.eval_every if config.eval_every > 0 else config.steps,
            checkpoint_every=config.checkpoint_every, checkpoint_unit="steps", keep_best=True,
        )
        evaluation = Evaluation(config.env, _protocol(config), config.env_kwargs, expert_names=True)
        self.driver = RunDriver(self, plan, evaluation, self.out_dir, progress=progress)

    def _build(self, config: ExpertConfig) -> None:
        env_id = resolve_env_id(config.env)
        self.policy = Policy.for_env(
            env_id,
            self.rollouts.single_observation_space,
            self.rollouts.single_action_space,
            hidden=config.hidden,
            log_std_init=config.log_std_init,
            activation=config.activation,
        )
        self.critic = MultiHeadCritic(
            self.policy.obs_dim, ["env"], config.hidden, activation_by_name(config.activation)
        )
        self.shuffle_gen = torch.Generator().manual_seed(config.seed + 1)
        # PPO's joint Adam or TRPO's critic Adam (state.pt's "optimizer"), the minibatches from shuffle_gen.
        self.update = make_expert_update(config, self.policy.actor, self.critic, self.shuffle_gen)
        self.return_scaler = ReturnScaler(config.num_envs, config.gamma)
        self.iteration = 0
        self.env_steps = 0
        self.rollouts.start(config.seed, self.policy)

    def train(self) -> dict[str, float]:
        """Train until ``config.steps`` env steps; returns the last evaluation's stats and
        ``env_steps``. Ends with ``policy.pt``."""
        last = self.driver.run()
        return {**last, "env_steps": float(self.env_steps)}

    def resume(self) -> None:
        """Continue from ``out_dir/state.pt`` (see the class docstring for what is exact)."""
        self.driver.resume()

    def close(self) -> None:
        """Close the env."""
        self.rollouts.close()

    def iterate(self) -> dict[str, float]:
        """One iteration: rollout -> scaled reward -> GAE -> policy step (-> critic fit)."""
        t_start = time.perf_counter()
        batch, _ = self.rollouts.collect(self.policy, self.config.rollout_steps)
        t_rollout = time.perf_counter()
        self.env_steps += batch.size
        self.iteration += 1
        stats = batch.episode_stats("rollout/")
        stats.update(self._policy_step(batch))
        stats.update({"time/rollout_s": t_rollout - t_start, "time/update_s": time.perf_counter() - t_rollout})
        return stats

    def _policy_step(self, batch: RolloutBatch) -> dict[str, float]:
        """Rewards -> advantages -> the optimiser's update; returns the stats."""
        config = self.config
        inputs = policy_inputs(self.policy, batch)
        train_reward = batch.rewards["env"] * np.float32(config.reward_scale)
        if config.normalize_rewards:
            train_reward = self.return_scaler.scale(train_reward, batch.terminated, batch.truncated)
        rewards = {"env": train_reward}
        advantages, returns, values = head_advantages(
            self.critic, batch, inputs, rewards, config.gamma, config.lam
        )
        adv = torch.from_numpy(advantages["env"].reshape(-1))
        ret = {"env": torch.from_numpy(returns["env"].reshape(-1))}
        old_values = {"env": torch.from_numpy(values["env"].reshape(-1))}
        return self.update.step(inputs, adv, ret, old_values, self.env_steps)

    # ------------------------------------------------------------------ the driver's view
    @property
    def steps_done(self) -> int:
        return self.env_steps

    @property
    def steps_per_iteration(self) -> int:
        return self.config.batch_size

    def start(self) -> dict[str, float]:
        """The untrained policy as ``checkpoints/policy_0.pt`` (under-trained checkpoints are
        where negative demonstrations come from)."""
        if self.out_dir is not None:
            (self.out_dir / "checkpoints").mkdir(parents=True, exist_ok=True)
            if self.config.checkpoint_every > 0:
                self._save_snapshot(self.out_dir)
        return {}

    def log_head(self) -> dict[str, float]:
        return {"iteration": self.iteration, "env_steps": self.env_steps, "eval_return": math.nan}

    def run_config(self) -> dict[str, Any]:
        return {**asdict(self.config), "eval_seeds": list(_protocol(self.config).seeds)}

    def checkpoint_config(self) -> dict[str, Any]:
        return asdict(self.config)

    def policy_metadata(self) -> dict[str, Any]:
        return {"env_steps": self.env_steps, "algo": self.config.algo, "seed": self.config.seed}

    def on_checkpoint(self, out_dir: Path) -> None:
        """``checkpoints/policy_<env_steps>.pt`` with every checkpoint (none with ``checkpoint_every = 0``)."""
        if self.config.checkpoint_every > 0:
            self._save_snapshot(out_dir)

    def _save_snapshot(self, out_dir: Path) -> None:
        self.policy.save(out_dir / "checkpoints" / f"policy_{self.env_steps}.pt",
                         metadata={"env_steps": self.env_steps, "algo": self.config.algo})

    def state_parts(self) -> StateParts:
        """The entries ``state.pt`` has always had, plus the rollout's (``rollout``, ``env_state``)."""
        return (
            StateParts()
            .add("policy", _PolicyEntry(self.policy))
            .add("critic", self.critic)
            .add("optimizer", self.update.optimizer)
            .add("return_scaler", self.return_scaler)
            .add("shuffle_generator", GeneratorState(self.shuffle_gen))
            .merge(Attributes(self, iteration=int, env_steps=int))
            .add("rng", GlobalRNG())
            .merge(_LegacyRollout(RolloutsState(self.rollouts, self.config.seed, episodes_cut=False)))
        )


class _PolicyEntry:
    """``state.pt``'s ``policy`` entry: the policy's config and weights."""

    def __init__(self, policy: Policy) -> None:
        self.policy = policy

    def state_dict(self) -> dict[str, Any]:
        return {"config": self.policy.config(), "state_dict": self.policy.state_dict()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.policy.load_state_dict(state["state_dict"])


class _LegacyRollout:
    """The rollout entries, reading ``state.pt`` files from before the run driver too: those
    hold ``rollout_generator`` (the sampling generator) and no episode state, so the episodes
    start again from the reset of the checkpoint's iteration, as such runs always resumed."""

    def __init__(self, part: RolloutsState) -> None:
        self.part = part

    def state_dict(self) -> dict[str, Any]:
        return self.part.state_dict()

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if "rollout" not in state:
            rollout = {"generator": state["rollout_generator"], "env_steps": state["env_steps"]}
            state = {**state, "rollout": rollout, "env_state": None}
        self.part.load_state_dict(state)


def _protocol(config: ExpertConfig) -> EvalProtocol:
    # A fixed evaluation seed (far from the training seeds): successive evaluations and all
    # training seeds see the same start states, so curves differ by policy, not by luck of the
    # draw (on Pendulum-v1, 10-episode sets drawn with different seeds differ by ~50 in mean).
    return EvalProtocol(resolve_env_id(config.env), config.eval_episodes, config.eval_seed)


def train_expert(
    config: ExpertConfig,
    out_dir: str | Path,
    resume: bool = False,
    progress: Callable[[dict[str, Any]], None] | None = None,
) -> Path:
    """Train a policy on the true reward; returns the path of the final ``policy.pt``.

    ``progress`` is given every logged row (e.g. :class:`mixgail.progress.ConsoleProgress`);
    None keeps the run quiet.

    With ``resume=True`` training continues from ``out_dir/state.pt`` (same config): exact on
    an env with snapshots; otherwise the episodes restart (see :class:`ExpertTrainer`).
    """
    train_or_resume(ExpertTrainer(config, out_dir, progress=progress), resume)
    return Path(out_dir) / "policy.pt"
