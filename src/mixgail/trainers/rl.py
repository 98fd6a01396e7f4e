"""The expert trainer: PPO or TRPO on the env's true reward.

One iteration (:meth:`ExpertTrainer.iterate`) reads top to bottom: rollout -> reward (true
``env`` reward, scaled) -> advantages (GAE per critic head) -> policy step (PPO or TRPO) ->
critic fit (TRPO). Evaluation, checkpoints and the log are the run driver's
(:mod:`mixgail.trainers.driver`). The per-iteration helpers live in
:mod:`mixgail.trainers.common`, shared with the adversarial trainers.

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
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
import torch

from mixgail import config_fields
from mixgail.algos.critic_fit import fit_critic
from mixgail.algos.ppo import PPOBatch, PPOConfig, ppo_update
from mixgail.algos.trpo import TRPOConfig, trpo_step
from mixgail.data.buffer import RolloutBatch
from mixgail.envs.make import canonical_env_id, resolve_env_id
from mixgail.envs.profiles import ProfileTable, env_profile
from mixgail.errors import MixgailError
from mixgail.evaluation import EVAL_SEED, EvalProtocol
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
from mixgail.trainers.rollouts import OwnEnv

STATE_KIND = "expert_state"
STATE_FILE = "state.pt"
ALGOS = ("ppo", "trpo")


@dataclass(frozen=True)
class ExpertConfig:
    """Hyperparameters of ``mixgail expert`` (PPO / TRPO on the true reward); each docstring is its
    option's help, ``ppo`` / ``trpo``'s fields are the options ``--ppo-*`` / ``--trpo-*``."""

    env: str = "Pendulum-v1"
    """Gymnasium env id (RCCar-v0, Racing-v0 or any env with a Box action space)."""
    algo: str = "ppo"
    """Policy optimiser: ppo or trpo."""
    steps: int = 300_000
    """Training budget in env steps (summed over the sub-envs)."""
    seed: int = 0
    """Seed of everything (envs get seed + i, torch, numpy, python)."""
    num_envs: int = 8
    """Parallel sub-envs B."""
    rollout_steps: int = 256
    """Steps per sub-env per iteration T (batch = T * B env steps)."""
    gamma: float = 0.99
    """Discount factor."""
    lam: float = 0.95
    """GAE lambda."""
    hidden: tuple[int, ...] = (64, 64)
    """Hidden layer widths of the actor and critic MLPs."""
    activation: str = "tanh"
    """Hidden activation: tanh, relu or elu."""
    log_std_init: float = -0.5
    """Initial log standard deviation of the Gaussian actor (actor space, bounds = +-1)."""
    reward_scale: float = 1.0
    """Multiply the env reward by this for training (statistics stay in true units)."""
    normalize_rewards: bool = True
    """Divide training rewards by the running std of the discounted return (after reward_scale)."""
    lr: float = 3e-4
    """Adam learning rate (PPO: actor and critic jointly)."""
    anneal_lr: bool = True
    """PPO: decay the learning rate linearly to 0 over the budget."""
    critic_lr: float = 1e-3
    """TRPO: Adam learning rate of the critic fit."""
    critic_epochs: int = 5
    """TRPO: critic fitting epochs per iteration."""
    critic_minibatch: int = 256
    """TRPO: critic fitting minibatch size."""
    ppo: PPOConfig = field(default_factory=PPOConfig)
    """PPO settings (used when algo = ppo)."""
    trpo: TRPOConfig = field(default_factory=TRPOConfig)
    """TRPO settings (used when algo = trpo)."""
    eval_every: int = 25_000
    """Evaluate every this many env steps (deterministic policy, true reward); 0: only at the end."""
    eval_episodes: int = 10
    """Episodes per evaluation."""
    eval_seed: int = EVAL_SEED
    """First reset seed of the evaluation episodes (one episode per seed, ``eval_seed`` ..
    ``eval_seed + eval_episodes - 1``); the default is the env's evaluation protocol, shared
    with ``mixgail train`` and the score references (docs/evaluation.md)."""
    checkpoint_every: int = 50_000
    """Save checkpoints/policy_<env_steps>.pt every this many env steps; 0: only the final policy."""
    torch_threads: int = field(default=1, metadata={config_fields.OPTION: "--threads"})
    """torch.set_num_threads for this run (1 per worker process is the sweep default)."""
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    """Extra keyword arguments for the env constructor."""

    def __post_init__(self) -> None:
        # The only write: normalising the widths as given (a list from JSON), before anyone sees it.
        object.__setattr__(self, "hidden", tuple(int(h) for h in self.hidden))

    def validate(self) -> None:
        """Raise MixgailError (one line, naming the option) for invalid values (before anything
        is written)."""
        if self.algo not in ALGOS:
            raise MixgailError(f"unknown {_option('algo')} {self.algo!r}; choose ppo or trpo")
        for name, kind, low, inclusive, high in (
            ("steps", int, 0, False, None), ("num_envs", int, 1, True, None), ("rollout_steps", int, 1, True, None),
            ("eval_episodes", int, 1, True, None), ("torch_threads", int, 1, True, None),
            ("critic_minibatch", int, 1, True, None), ("eval_every", int, 0, True, None),
            ("checkpoint_every", int, 0, True, None), ("critic_epochs", int, 0, True, None),
            ("gamma", float, 0.0, False, 1.0), ("lam", float, 0.0, True, 1.0), ("lr", float, 0.0, False, None),
            ("critic_lr", float, 0.0, False, None), ("reward_scale", float, 0.0, False, None),
        ):  # fmt: skip
            config_fields.check_number(_option(name), getattr(self, name), kind, low, inclusive, high)
        config_fields.check_widths(_option("hidden"), self.hidden)
        self._validate_steps()
        activation_by_name(self.activation)
        resolve_env_id(self.env)

    def _validate_steps(self) -> None:
        """The PPO and TRPO settings (``--ppo-*``, ``--trpo-*``): types and ranges."""
        for parent, name, kind, low, inclusive, high in (
            ("ppo", "clip_range", float, 0.0, False, None), ("ppo", "epochs", int, 1, True, None),
            ("ppo", "minibatch_size", int, 1, True, None), ("ppo", "target_kl", float, 0.0, False, None),
            ("ppo", "value_coef", float, 0.0, True, None), ("ppo", "value_clip", float, 0.0, False, None),
            ("ppo", "entropy_coef", float, 0.0, True, None), ("ppo", "max_grad_norm", float, 0.0, False, None),
            ("trpo", "max_kl", float, 0.0, False, None), ("trpo", "damping", float, 0.0, True, None),
            ("trpo", "cg_iters", int, 1, True, None), ("trpo", "backtrack_iters", int, 1, True, None),
            ("trpo", "backtrack_coef", float, 0.0, False, 1.0), ("trpo", "entropy_coef", float, 0.0, True, None),
            ("trpo", "fisher_fraction", float, 0.0, False, 1.0),
        ):  # fmt: skip
            value, option = getattr(getattr(self, parent), name), config_fields.nested_option_name(parent, name)
            if value is not None or name not in ("target_kl", "value_clip"):  # None: never / no clipping
                config_fields.check_number(option, value, kind, low, inclusive, high)

    @property
    def batch_size(self) -> int:
        """Env steps per iteration (rollout_steps * num_envs)."""
        return self.rollout_steps * self.num_envs

    @classmethod
    def for_env(cls, env: str, **overrides: Any) -> ExpertConfig:
        """The defaults, then the env's preset (its profile's ``expert_preset``), then ``overrides``.

        ``overrides`` are field names; ``ppo`` / ``trpo`` accept dicts of their fields, which
        update the preset's values rather than replacing them.
        """
        data = asdict(cls(env=env))
        preset = env_profile(canonical_env_id(env)).expert_preset or {}
        for source in (preset, overrides):
            for key, value in source.items():
                if key in ("ppo", "trpo") and isinstance(value, dict):
                    data[key].update(value)
                else:
                    data[key] = value
        return cls.from_dict(data)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ExpertConfig:
        """Rebuild from :func:`dataclasses.asdict` output (e.g. config.json, a checkpoint)."""
        known = {f.name for f in fields(cls)}
        kwargs = {k: v for k, v in data.items() if k in known}
        kwargs["ppo"] = PPOConfig(**kwargs.get("ppo", {}))
        kwargs["trpo"] = TRPOConfig(**kwargs.get("trpo", {}))
        kwargs["hidden"] = tuple(kwargs.get("hidden", (64, 64)))
        return cls(**kwargs)


def _option(name: str) -> str:
    """The ``mixgail expert`` option of ExpertConfig field ``name`` (what the error messages name)."""
    return config_fields.option_name(ExpertConfig, name)


EXPERT_PRESETS = ProfileTable("expert_preset", strip_namespace="mixgail/")
"""Per-env tuned values applied by :meth:`ExpertConfig.for_env` (and so by ``mixgail expert``):
a view of the profiles' ``expert_preset`` (:mod:`mixgail.envs.profiles`), keyed ``RCCar-v0``,
``Pendulum-v1``, ..."""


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
        if config.algo == "ppo":
            params = list(self.policy.actor.parameters()) + list(self.critic.parameters())
            self.optimizer: torch.optim.Optimizer = torch.optim.Adam(params, lr=config.lr, eps=1e-5)
        else:
            self.optimizer = torch.optim.Adam(self.critic.parameters(), lr=config.critic_lr)
        self.shuffle_gen = torch.Generator().manual_seed(config.seed + 1)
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
        """Rewards -> advantages -> policy step (-> critic fit); returns the stats."""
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
        if config.algo == "ppo":
            if config.anneal_lr:
                for group in self.optimizer.param_groups:
                    group["lr"] = config.lr * max(0.0, 1.0 - self.env_steps / config.steps)
            ppo_batch = PPOBatch(
                obs_norm=inputs.obs_norm,
                actions=inputs.actions,
                old_log_probs=inputs.old_log_probs,
                advantages=adv,
                returns=ret,
                old_values={"env": torch.from_numpy(values["env"].reshape(-1))},
            )
            return ppo_update(self.policy.actor, self.critic, self.optimizer, ppo_batch, config.ppo,
                              generator=self.shuffle_gen)
        stats = trpo_step(self.policy.actor, inputs.obs_norm, inputs.actions, adv,
                          inputs.old_log_probs, config.trpo)
        stats.update(
            fit_critic(self.critic, inputs.obs_norm, ret, self.optimizer, config.critic_epochs,
                       config.critic_minibatch, generator=self.shuffle_gen)
        )
        return stats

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
            .add("optimizer", self.optimizer)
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
