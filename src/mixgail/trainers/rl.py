"""The expert trainer: PPO or TRPO on the env's true reward.

One iteration reads top to bottom: rollout -> reward (true ``env`` reward, scaled) ->
advantages (GAE per critic head) -> policy step (PPO or TRPO) -> critic fit (TRPO) ->
evaluation / checkpoints -> log. The per-iteration helpers live in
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
from mixgail.checkpoint import load_checkpoint, save_checkpoint
from mixgail.data.buffer import RolloutBatch
from mixgail.data.rollout import RolloutState, collect_rollout
from mixgail.envs.make import canonical_env_id, make_vec_env, resolve_env_id
from mixgail.envs.profiles import ProfileTable, env_profile
from mixgail.errors import MixgailError
from mixgail.evaluation import EVAL_SEED, EvalProtocol, evaluate
from mixgail.logging import RunLogger
from mixgail.nets.critic import MultiHeadCritic
from mixgail.nets.mlp import activation_by_name
from mixgail.nets.normalizer import ReturnScaler
from mixgail.nets.policy import Policy
from mixgail.seeding import get_rng_state, seed_everything, set_rng_state
from mixgail.trainers.common import head_advantages, policy_inputs

STATE_KIND = "expert_state"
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
        if self.steps <= 0:
            raise MixgailError(f"{_option('steps')} must be > 0, got {self.steps}")
        for name in ("num_envs", "rollout_steps", "eval_episodes", "torch_threads",
                     "critic_minibatch"):
            if getattr(self, name) < 1:
                raise MixgailError(f"{_option(name)} must be >= 1, got {getattr(self, name)}")
        for name in ("eval_every", "checkpoint_every", "critic_epochs"):
            if getattr(self, name) < 0:
                raise MixgailError(f"{_option(name)} must be >= 0, got {getattr(self, name)}")
        if not 0.0 < self.gamma <= 1.0:
            raise MixgailError(f"{_option('gamma')} must be in (0, 1], got {self.gamma}")
        if not 0.0 <= self.lam <= 1.0:
            raise MixgailError(f"{_option('lam')} must be in [0, 1], got {self.lam}")
        if any(h < 1 for h in self.hidden):
            raise MixgailError(f"{_option('hidden')} must be layer widths >= 1, got {self.hidden}")
        for name in ("lr", "critic_lr", "reward_scale"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                raise MixgailError(f"{_option(name)} must be > 0, got {getattr(self, name)}")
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
@dataclass
class _Run:
    """Everything that changes during training (what state.pt holds)."""

    policy: Policy
    critic: MultiHeadCritic
    optimizer: torch.optim.Optimizer
    shuffle_gen: torch.Generator
    return_scaler: ReturnScaler
    iteration: int = 0
    env_steps: int = 0
    next_eval: int = 0
    next_checkpoint: int = 0
    elapsed: float = 0.0
    best_eval: float = -math.inf
    """Best evaluation return so far (``policy_best.pt`` holds that policy)."""


def _build(config: ExpertConfig, env: Any) -> _Run:
    env_id = resolve_env_id(config.env)
    policy = Policy.for_env(
        env_id,
        env.single_observation_space,
        env.single_action_space,
        hidden=config.hidden,
        log_std_init=config.log_std_init,
        activation=config.activation,
    )
    critic = MultiHeadCritic(
        policy.obs_dim, ["env"], config.hidden, activation_by_name(config.activation)
    )
    if config.algo == "ppo":
        params = list(policy.actor.parameters()) + list(critic.parameters())
        optimizer: torch.optim.Optimizer = torch.optim.Adam(params, lr=config.lr, eps=1e-5)
    else:
        optimizer = torch.optim.Adam(critic.parameters(), lr=config.critic_lr)
    shuffle_gen = torch.Generator().manual_seed(config.seed + 1)
    return _Run(policy, critic, optimizer, shuffle_gen, ReturnScaler(config.num_envs, config.gamma))


def _state_dict(config: ExpertConfig, run: _Run, rollout: RolloutState) -> dict[str, Any]:
    return {
        "kind": STATE_KIND,
        "config": asdict(config),
        "policy": {"config": run.policy.config(), "state_dict": run.policy.state_dict()},
        "critic": run.critic.state_dict(),
        "optimizer": run.optimizer.state_dict(),
        "return_scaler": run.return_scaler.state_dict(),
        "rng": get_rng_state(),
        "rollout_generator": rollout.generator.get_state() if rollout.generator else None,
        "shuffle_generator": run.shuffle_gen.get_state(),
        "iteration": run.iteration,
        "env_steps": run.env_steps,
        "next_eval": run.next_eval,
        "next_checkpoint": run.next_checkpoint,
        "elapsed": run.elapsed,
        "best_eval": run.best_eval,
    }


def _policy_step(config: ExpertConfig, run: _Run, batch: RolloutBatch) -> dict[str, float]:
    """Rewards -> advantages -> policy step (-> critic fit); returns the stats."""
    inputs = policy_inputs(run.policy, batch)
    train_reward = batch.rewards["env"] * np.float32(config.reward_scale)
    if config.normalize_rewards:
        train_reward = run.return_scaler.scale(train_reward, batch.terminated, batch.truncated)
    rewards = {"env": train_reward}
    advantages, returns, values = head_advantages(
        run.critic, batch, inputs, rewards, config.gamma, config.lam
    )
    adv = torch.from_numpy(advantages["env"].reshape(-1))
    ret = {"env": torch.from_numpy(returns["env"].reshape(-1))}
    if config.algo == "ppo":
        if config.anneal_lr:
            for group in run.optimizer.param_groups:
                group["lr"] = config.lr * max(0.0, 1.0 - run.env_steps / config.steps)
        ppo_batch = PPOBatch(
            obs_norm=inputs.obs_norm,
            actions=inputs.actions,
            old_log_probs=inputs.old_log_probs,
            advantages=adv,
            returns=ret,
            old_values={"env": torch.from_numpy(values["env"].reshape(-1))},
        )
        return ppo_update(run.policy.actor, run.critic, run.optimizer, ppo_batch, config.ppo,
                          generator=run.shuffle_gen)
    stats = trpo_step(run.policy.actor, inputs.obs_norm, inputs.actions, adv,
                      inputs.old_log_probs, config.trpo)
    stats.update(
        fit_critic(run.critic, inputs.obs_norm, ret, run.optimizer, config.critic_epochs,
                   config.critic_minibatch, generator=run.shuffle_gen)
    )
    return stats


def _protocol(config: ExpertConfig) -> EvalProtocol:
    return EvalProtocol(resolve_env_id(config.env), config.eval_episodes, config.eval_seed)


def _evaluate(config: ExpertConfig, policy: Policy) -> dict[str, float]:
    # A fixed evaluation seed (far from the training seeds): successive evaluations and all
    # training seeds see the same start states, so curves differ by policy, not by luck of the
    # draw (on Pendulum-v1, 10-episode sets drawn with different seeds differ by ~50 in mean).
    result = evaluate(config.env, policy, _protocol(config), env_kwargs=config.env_kwargs)
    stats = {
        "eval_return": result["return_mean"],
        "eval/return_std": result["return_std"],
        "eval/ep_length": result["length_mean"],
    }
    for key, value in result.items():
        if key.endswith("_mean") and key not in ("return_mean", "length_mean"):
            stats[f"eval/{key[: -len('_mean')]}"] = value
    return stats


def train_expert(
    config: ExpertConfig,
    out_dir: str | Path,
    resume: bool = False,
    progress: Callable[[dict[str, Any]], None] | None = None,
) -> Path:
    """Train a policy on the true reward; returns the path of the final ``policy.pt``.

    ``progress`` is given every logged row (e.g. :class:`mixgail.progress.ConsoleProgress`);
    None keeps the run quiet.

    With ``resume=True`` training continues from ``out_dir/state.pt`` (same config). A resumed
    run reloads the networks, optimiser and RNG states, but restarts the env episodes (they are
    reset with seed ``seed + 7919 * iteration``), so it is deterministic given its history
    without being bit-identical to an uninterrupted run.
    """
    config.validate()
    out_dir = Path(out_dir)
    torch.set_num_threads(config.torch_threads)
    seed_everything(config.seed)
    env = make_vec_env(config.env, config.num_envs, **config.env_kwargs)
    try:
        run = _build(config, env)
        if resume:
            saved = load_checkpoint(out_dir / "state.pt", kind=STATE_KIND)
            run.policy.load_state_dict(saved["policy"]["state_dict"])
            run.critic.load_state_dict(saved["critic"])
            run.optimizer.load_state_dict(saved["optimizer"])
            run.return_scaler.load_state_dict(saved["return_scaler"])
            run.shuffle_gen.set_state(saved["shuffle_generator"])
            for name in ("iteration", "env_steps", "next_eval", "next_checkpoint", "elapsed"):
                setattr(run, name, saved[name])
            run.best_eval = float(saved.get("best_eval", -math.inf))  # older state files lack it
            set_rng_state(saved["rng"])
            rollout = RolloutState.start(env, seed=config.seed + 7919 * run.iteration)
            if saved["rollout_generator"] is not None:
                rollout.generator = torch.Generator()
                rollout.generator.set_state(saved["rollout_generator"])
            rollout.env_steps = run.env_steps
        else:
            rollout = RolloutState.start(env, seed=config.seed)
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / "checkpoints").mkdir(exist_ok=True)
        logger = RunLogger(out_dir, append=resume, sinks=[progress] if progress is not None else [])
        logger.write_config({**asdict(config), "eval_seeds": list(_protocol(config).seeds)})
        with logger:
            _train_loop(config, run, env, rollout, logger, out_dir)
    finally:
        env.close()
    policy_path = out_dir / "policy.pt"
    run.policy.save(policy_path, metadata={"env_steps": run.env_steps, "algo": config.algo,
                                           "seed": config.seed})
    return policy_path


def _train_loop(
    config: ExpertConfig,
    run: _Run,
    env: Any,
    rollout: RolloutState,
    logger: RunLogger,
    out_dir: Path,
) -> None:
    ckpt_dir = out_dir / "checkpoints"
    if config.checkpoint_every > 0 and run.env_steps == 0:
        run.policy.save(ckpt_dir / "policy_0.pt", metadata={"env_steps": 0, "algo": config.algo})
        run.next_checkpoint = config.checkpoint_every
    if run.env_steps == 0:
        run.next_eval = config.eval_every if config.eval_every > 0 else config.steps
    while run.env_steps < config.steps:
        t_start = time.perf_counter()
        batch = collect_rollout(env, run.policy, config.rollout_steps, rollout)
        t_rollout = time.perf_counter()
        run.env_steps += batch.size
        run.iteration += 1
        stats = _policy_step(config, run, batch)
        t_update = time.perf_counter()

        row: dict[str, float] = {"iteration": run.iteration, "env_steps": run.env_steps}
        final = run.env_steps >= config.steps
        if run.env_steps >= run.next_eval or final:
            row.update(_evaluate(config, run.policy))
            if row["eval_return"] > run.best_eval:
                # RL curves need not end at their best (PPO on Torcs-v0 leaves the track again
                # after driving whole episodes): keep the best evaluated policy too.
                run.best_eval = float(row["eval_return"])
                run.policy.save(out_dir / "policy_best.pt", metadata={
                    "env_steps": run.env_steps, "algo": config.algo, "seed": config.seed,
                    "eval_return": run.best_eval})
            while run.next_eval <= run.env_steps:
                run.next_eval += config.eval_every if config.eval_every > 0 else config.steps
        else:
            row["eval_return"] = math.nan
        row.update(batch.episode_stats("rollout/"))
        row.update(stats)
        checkpointed = config.checkpoint_every > 0 and (run.env_steps >= run.next_checkpoint or final)
        if checkpointed:
            run.policy.save(
                ckpt_dir / f"policy_{run.env_steps}.pt",
                metadata={"env_steps": run.env_steps, "algo": config.algo},
            )
            while run.next_checkpoint <= run.env_steps:
                run.next_checkpoint += config.checkpoint_every
        t_end = time.perf_counter()
        run.elapsed += t_end - t_start
        row.update(
            {
                "time/sps": batch.size / max(t_end - t_start, 1e-9),
                "time/rollout_s": t_rollout - t_start,
                "time/update_s": t_update - t_rollout,
                "time/elapsed_s": run.elapsed,
            }
        )
        logger.log(row, step=run.env_steps)
        if checkpointed or final:
            # The resumable state goes with every policy checkpoint (and the end of training).
            save_checkpoint(out_dir / "state.pt", _state_dict(config, run, rollout))
