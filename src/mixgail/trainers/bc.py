"""A behaviour-cloning run: ``mixgail train --algo bc --env ID --expert PATH --steps N --out DIR``.

BC never steps the env to learn, so its budget ``steps`` counts *gradient steps* (minibatches
of the expert data), and every progress row has ``env_steps = 0``. The policy is evaluated on
the true reward every ``eval_every`` gradient steps (and before the first one) with
:func:`mixgail.evaluation.evaluate`; the run directory gets

- ``config.json``: the resolved :class:`BCConfig` plus the performance scale used;
- ``progress.csv``: ``bc_steps, env_steps, bc/loss, bc/nll, bc/entropy, bc/mse, bc/std,
  eval_return, scaled_performance, eval/*, time/*`` (one row per evaluation; ``bc/*`` are
  means over the gradient steps since the previous row, the first row's over the whole data;
  ``time/sps`` and ``time/elapsed`` as in every run, :mod:`mixgail.trainers.driver`);
- ``tb/``: the same scalars for TensorBoard, at ``step = bc_steps``;
- ``policy.pt``: the final policy, loadable with ``Policy.load``;
- ``checkpoint.pt``: the resumable state after the last row (``--resume`` continues from it).

The settings, :class:`BCConfig`, live in :mod:`mixgail.trainers.bc_config` (free of torch, for
the CLI's ``--help``).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from mixgail.algos.bc import bc_step, evaluate_bc_loss, make_bc_optimizer, minibatches, prepare_bc_data
from mixgail.data.demonstrations import Demonstrations, load_demonstrations
from mixgail.errors import MixgailError
from mixgail.nets.policy import Policy
from mixgail.seeding import seed_everything
from mixgail.trainers.driver import (
    Attributes,
    ConfigLearner,
    Evaluation,
    GlobalRNG,
    RunDriver,
    RunPlan,
    StateParts,
    check_same_config,
    train_or_resume,
)
from mixgail.trainers.bc_config import BCConfig

CHECKPOINT_FILE = "checkpoint.pt"
"""A BC run's resumable checkpoint, in its run directory."""
CHECKPOINT_KIND = "bc-run"

BC_COLUMNS = ["bc_steps", "env_steps", "bc/loss", "bc/nll", "bc/entropy", "bc/mse", "bc/std",
              "eval_return", "scaled_performance"]  # fmt: skip
"""The first columns of a BC run's progress.csv, in order."""


class BCTrainer(ConfigLearner):
    """Behaviour cloning as a run-driver learner (:mod:`mixgail.trainers.driver`): one
    iteration is the gradient steps up to the next evaluation (``eval_every``, or the end of
    the budget), so every progress row has an evaluation; the row before the first step
    carries the loss over the whole data. Each iteration ends with ``checkpoint.pt``
    (:data:`CHECKPOINT_FILE`: the policy with its normaliser, the optimiser, the minibatch
    stream, the counters); :meth:`resume` continues from it exactly, to the same weights as a
    run that was never stopped.

    Args:
        config: the run's configuration (validated; ``env`` resolved to its registered id).
        out_dir: run directory (created); None writes nothing.
        expert: the dataset, if already loaded; otherwise read from ``config.expert`` (and
            checked against the env's spaces).
        progress: a sink given every logged row (None: quiet).
    """

    def __init__(self, config: BCConfig, out_dir: str | os.PathLike | None, expert: Demonstrations | None = None,
                 progress: Callable[[dict[str, Any]], None] | None = None) -> None:
        from mixgail.envs.make import make_vec_env, resolve_env_id
        from mixgail.evaluation import eval_protocol
        from mixgail.trainers.scaling import score_reference_for_run

        config = self.config = config.replace(env=resolve_env_id(config.env))  # validated
        torch.set_num_threads(config.torch_threads)
        seed_everything(config.seed)
        probe = make_vec_env(config.env, 1, **config.env_kwargs)
        try:
            if expert is None:
                if not config.expert:
                    raise MixgailError("behaviour cloning needs an expert dataset (--expert PATH)")
                expert = load_demonstrations(config.expert, env=probe, label="expert")
            if expert.label != "expert":
                raise MixgailError(f"{config.expert or 'the dataset'} is labelled {expert.label!r}, not 'expert'")
            self.policy = Policy.for_env(
                config.env, probe.single_observation_space, probe.single_action_space,
                hidden=config.policy_hidden, log_std_init=config.log_std_init,
            )  # fmt: skip
        finally:
            probe.close()
        self.protocol = eval_protocol(config.env, config.eval_episodes, config.eval_seed)
        self.reference = score_reference_for_run(expert, self.protocol, config.env_kwargs, where=config.expert)
        self.obs_norm, self.actions = prepare_bc_data(self.policy, expert)  # fits the normaliser on s_E
        self.policy.normalizer.frozen = True  # BC learns from fixed statistics; evaluation freezes anyway
        self.optimizer = make_bc_optimizer(self.policy, config.lr)
        self._batches = minibatches(expert.num_pairs, config.batch_size, torch.Generator().manual_seed(config.seed))
        self.rollouts = None
        self.iteration = 0
        self.bc_steps = 0
        plan = RunPlan(kind=CHECKPOINT_KIND, checkpoint_file=CHECKPOINT_FILE, eval_every=config.eval_every,
                       eval_at_start=True, checkpoint_every=1, progress_key="bc_steps", columns=tuple(BC_COLUMNS))
        evaluation = Evaluation(config.env, self.protocol, config.env_kwargs, self.reference)
        self.driver = RunDriver(self, plan, evaluation, out_dir, progress=progress)

    def train(self) -> dict[str, float]:
        """Run the budget; returns the last progress row."""
        self.driver.run()
        return self.driver.last_row

    def resume(self) -> None:
        """Continue from the run directory's ``checkpoint.pt`` (same config; the budget may grow)."""
        self.driver.resume()

    def close(self) -> None:
        """Nothing to release (BC holds no env)."""

    def iterate(self) -> dict[str, float]:
        """The gradient steps up to the next evaluation; their mean ``bc/*`` stats."""
        cfg = self.config
        count = min(cfg.eval_every - self.bc_steps % cfg.eval_every, cfg.steps - self.bc_steps)
        window = []
        for _ in range(count):
            index = next(self._batches)
            window.append(bc_step(self.policy, self.optimizer, self.obs_norm[index], self.actions[index],
                                  cfg.ent_coef, cfg.min_log_std))  # fmt: skip
        self.bc_steps += count
        self.iteration += 1
        return {k: float(np.mean([w[k] for w in window])) for k in window[0]}

    # ------------------------------------------------------------------ the driver's view
    @property
    def steps_done(self) -> int:
        return self.bc_steps

    @property
    def steps_per_iteration(self) -> int:
        return self.config.eval_every

    def start(self) -> dict[str, float]:
        """The loss over the whole data before the first step (the first row's ``bc/*``)."""
        return evaluate_bc_loss(self.policy, self.obs_norm, self.actions, self.config.ent_coef)

    def log_head(self) -> dict[str, float]:
        return {"bc_steps": float(self.bc_steps), "env_steps": 0.0}

    def run_config(self) -> dict[str, Any]:
        return {**self.config.to_dict(), "eval_seeds": list(self.protocol.seeds),
                "score_reference": self.reference.to_dict()}

    def checkpoint_config(self) -> dict[str, Any]:
        return self.config.to_dict()

    def check_resumable(self, state: dict[str, Any], path: Path) -> None:
        saved = dict(state.get("config") or {})
        check_same_config({**saved, "steps": self.config.steps}, self.config.to_dict(), path)

    def policy_metadata(self) -> dict[str, Any]:
        return {"env_steps": 0, "bc_steps": self.bc_steps, "algo": "bc"}

    def state_parts(self) -> StateParts:
        """The policy (weights and normaliser), the optimiser, the minibatch stream, the counters."""
        return (
            StateParts()
            .add("policy", self.policy)
            .add("optimizer", self.optimizer)
            .add("minibatches", self._batches)
            .merge(Attributes(self, iteration=int, bc_steps=int))
            .add("rng", GlobalRNG())
        )


def train_bc(
    config: BCConfig, out_dir: str | os.PathLike | None, expert: Demonstrations | None = None,
    resume: bool = False,
) -> tuple[Policy, dict[str, float]]:
    """Behaviour-clone a fresh policy on the expert data; write the run into ``out_dir``.

    Args:
        config: the run's configuration.
        out_dir: run directory (created); None writes nothing (tests, notebooks).
        expert: the dataset, if already loaded; otherwise read from ``config.expert`` (and
            checked against the env's spaces).
        resume: continue the run in ``out_dir`` from its ``checkpoint.pt``.

    Returns:
        The trained policy and the last progress row.
    """
    trainer = BCTrainer(config, out_dir, expert)
    last = train_or_resume(trainer, resume)
    return trainer.policy, last
