"""`mixgail train --algo gail|mixgail|mixgail-gradient|bc ...`.

All options are parsed and checked here, in one place, into :class:`TrainOptions`; the
command then builds the config of the chosen method and calls one library function:
:func:`mixgail.trainers.bc.train_bc` for ``bc``, and
``mixgail.trainers.adversarial.train_adversarial(config, out_dir, resume=...)`` for the
adversarial methods.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import typer

from mixgail.cli.app import app
from mixgail.cli.console import checkpoint_env_steps, console_progress, nothing_to_do, quiet_option, report_interrupt
from mixgail.errors import MixgailError
from mixgail.locking import OutputLock
from mixgail.outputs import claim_output

TRAIN_ALGOS = ("gail", "mixgail", "mixgail-gradient", "bc")


_OPTION_OF_FIELD = {"torch_threads": "--threads", "rollout_backend": "--backend"}
"""Config fields whose option is not ``--`` + the field's name with dashes."""


def _option(field: str) -> str:
    """The command-line option that sets AdversarialConfig field ``field``."""
    return _OPTION_OF_FIELD.get(field, "--" + field.replace("_", "-"))


@dataclass(frozen=True)
class TrainOptions:
    """The parsed command line of ``mixgail train`` (None: not given, the method's default)."""

    algo: str
    env: str
    expert: Path
    negative: Path | None
    eta0: float | None
    eta_schedule: str | None
    eta_decay: float | None
    alpha: float | None
    bc_epochs: int | None
    steps: int
    seed: int
    out: Path
    resume: bool
    force: bool
    quiet: bool = False
    extra: tuple[tuple[str, object], ...] = ()
    """Further AdversarialConfig fields given on the command line (name, value)."""
    address: str | None = None
    """--address: the Ray cluster of --backend ray's rollout workers."""

    def _validate_workers(self) -> None:
        """--rollout-workers N >= 1; --backend and --address only with it (and --address only on ray)."""
        extra = dict(self.extra)
        workers, backend = extra.get("rollout_workers"), extra.get("rollout_backend")
        if workers is not None and workers < 1:
            raise MixgailError(f"--rollout-workers must be >= 1, got {workers} (leave it out for none: "
                               "the learner then steps the envs itself)")
        if backend is not None and workers is None:
            raise MixgailError("--backend places rollout workers; give --rollout-workers N with it")
        if self.address and backend != "ray":
            raise MixgailError("--address is the Ray cluster of --backend ray; give --backend ray "
                               "--rollout-workers N with it")

    def validate(self) -> None:
        """Checks that need no file or env (one-line MixgailError each)."""
        if self.algo not in TRAIN_ALGOS:
            raise MixgailError(f"unknown --algo {self.algo!r}; choose one of {', '.join(TRAIN_ALGOS)}")
        if self.steps <= 0:
            raise MixgailError(f"--steps must be > 0, got {self.steps}")
        if self.resume and self.force:
            raise MixgailError("--resume and --force contradict each other")
        if self.algo in ("mixgail", "mixgail-gradient") and self.negative is None:
            raise MixgailError(f"--algo {self.algo} needs negative demonstrations (--negative PATH)")
        if self.eta0 is not None and not (math.isfinite(self.eta0) and self.eta0 >= 0):
            raise MixgailError(f"--eta0 must be >= 0, got {self.eta0}")
        if self.alpha is not None and not (math.isfinite(self.alpha) and self.alpha > 0):
            raise MixgailError(f"--alpha must be > 0, got {self.alpha}")
        if self.eta_decay is not None and not (0 < self.eta_decay <= 1):
            raise MixgailError(f"--eta-decay must be in (0, 1], got {self.eta_decay}")
        if self.bc_epochs is not None and self.bc_epochs < 0:
            raise MixgailError(f"--bc-epochs must be >= 0, got {self.bc_epochs}")
        self._validate_workers()
        if self.algo == "bc":
            given = [name for name, value in (
                ("--negative", self.negative), ("--eta0", self.eta0), ("--eta-schedule", self.eta_schedule),
                ("--eta-decay", self.eta_decay), ("--alpha", self.alpha), ("--bc-epochs", self.bc_epochs),
            ) if value is not None]  # fmt: skip
            if given:
                raise MixgailError(
                    f"{', '.join(given)} do(es) not apply to --algo bc (its --steps are gradient steps)"
                )
            if self.resume:
                raise MixgailError("--resume is not supported for --algo bc (rerun it with --force)")
            if self.extra or self.address:
                names = [_option(k) for k, _ in self.extra] + (["--address"] if self.address else [])
                raise MixgailError(f"{', '.join(names)} do(es) not apply to --algo bc")
        elif self.algo == "gail" and self.negative is not None:
            raise MixgailError("--algo gail does not use negative demonstrations (drop --negative)")


def _claim(options: TrainOptions, checkpoint: str) -> OutputLock:
    """Lock --out and apply the run-directory rules (mixgail.outputs.claim_output)."""
    return claim_output(options.out, "run", force=options.force, resume=options.resume, checkpoint=checkpoint)


def run_training(options: TrainOptions) -> None:
    """Validate, prepare the output directory and run the chosen method."""
    options.validate()
    if not options.expert.exists():
        raise MixgailError(f"{options.expert}: dataset not found")
    if options.negative is not None and not options.negative.exists():
        raise MixgailError(f"{options.negative}: dataset not found")
    from mixgail.envs.make import resolve_env_id

    env_id = resolve_env_id(options.env)
    if options.algo == "bc":
        from mixgail.data.demonstrations import load_demonstrations
        from mixgail.trainers.bc import BCConfig, train_bc

        config = BCConfig(env=env_id, expert=str(options.expert), steps=options.steps, seed=options.seed)
        expert = load_demonstrations(options.expert, env=env_id, label="expert")  # fails before --force deletes
        with _claim(options, checkpoint="policy.pt"):
            _, last = train_bc(config, options.out, expert=expert)  # seconds: no progress bar
        typer.echo(
            f"bc: {options.steps} gradient steps, eval return {last['eval_return']:.4g}, "
            f"scaled performance {last['scaled_performance']:.3f}; policy at {options.out / 'policy.pt'}"
        )
        return
    _run_adversarial(options, env_id)


def _run_adversarial(options: TrainOptions, env_id: str) -> None:
    from mixgail.data.demonstrations import load_demonstrations
    from mixgail.trainers.adversarial import CHECKPOINT_FILE, CHECKPOINT_KIND, train_adversarial
    from mixgail.trainers.config import AdversarialConfig

    given = {
        "eta0": options.eta0, "eta_schedule": options.eta_schedule, "eta_decay": options.eta_decay,
        "alpha": options.alpha, "bc_epochs": options.bc_epochs,
    }  # fmt: skip
    config = AdversarialConfig(
        algo=options.algo, env=env_id, steps=options.steps, seed=options.seed,
        expert=str(options.expert), negative=str(options.negative or ""),
        **{k: v for k, v in given.items() if v is not None},
        **dict(options.extra),
    )  # fmt: skip
    # Read both datasets once up front so that bad data fails before --force deletes anything.
    # A Minari dataset not made by mixgail has no label: --expert / --negative give it one.
    load_demonstrations(options.expert, env=env_id, label="expert")
    if options.negative is not None:
        load_demonstrations(options.negative, env=env_id, label="negative")
    if config.rollout_workers and config.rollout_backend == "ray":
        # Before --force deletes anything: Ray is there and the cluster answers (bounded).
        from mixgail.ray_cluster import import_ray, probe

        import_ray()
        if options.address:
            probe(options.address)
    checkpoint, kind = options.out / CHECKPOINT_FILE, CHECKPOINT_KIND
    with _claim(options, checkpoint=CHECKPOINT_FILE):
        done = checkpoint_env_steps(checkpoint, kind) if options.resume else None
        if done is not None and done >= options.steps:
            typer.echo(nothing_to_do(options.out, done, options.steps))
            return
        with report_interrupt(options.out, checkpoint, kind), \
                console_progress(options.steps, options.algo, options.quiet) as progress:
            last = train_adversarial(config, options.out, resume=options.resume, progress=progress,
                                     ray_address=options.address) or {}
    if "eval_return" in last:
        typer.echo(
            f"{options.algo}: {int(last.get('env_steps', options.steps))} env steps, eval return {last['eval_return']:.4g}, "
            f"scaled performance {last.get('scaled_performance', float('nan')):.3f}; run in {options.out}"
        )


@app.command()
def train(
    algo: str = typer.Option(..., "--algo", help="gail | mixgail | mixgail-gradient | bc."),
    env: str = typer.Option(..., "--env", help="Env id, e.g. RCCar-v0."),
    expert: Path = typer.Option(..., "--expert", help="Expert dataset path."),
    steps: int = typer.Option(
        ..., "--steps", help="Budget: env steps (adversarial methods) or gradient steps (bc)."
    ),
    seed: int = typer.Option(0, "--seed", help="Seed of everything."),
    out: Path = typer.Option(..., "--out", help="Run directory."),
    negative: Path | None = typer.Option(None, "--negative", help="Negative dataset path (mixgail, mixgail-gradient)."),
    eta0: float | None = typer.Option(None, "--eta0", help="Initial eta (weight of CoR / of the negative term)."),
    eta_schedule: str | None = typer.Option(
        None, "--eta-schedule", help="constant | exponential | conditional."
    ),
    eta_decay: float | None = typer.Option(None, "--eta-decay", help="epsilon: eta <- epsilon * eta on decay."),
    alpha: float | None = typer.Option(None, "--alpha", help="Sharpness of CoR's Student-t kernel (> 0)."),
    bc_epochs: int | None = typer.Option(None, "--bc-epochs", help="BC pretraining epochs (adversarial methods)."),
    resume: bool = typer.Option(False, "--resume", help="Continue a killed run from its last checkpoint."),
    force: bool = typer.Option(False, "--force", help="Replace an existing run directory."),
    reward_form: str | None = typer.Option(None, "--reward-form", help="Policy reward from D: -logD | log(1-D) | logit."),
    cor_form: str | None = typer.Option(None, "--cor-form", help="CoR form: kernel-ratio | pairwise | nearest."),
    cor_method: str | None = typer.Option(None, "--cor-method", help="CoR computation method (exact, ...)."),
    cor_offset: float | None = typer.Option(
        None, "--cor-offset", help="Subtracted from CoR in the reward (default 0.5: centred, no survival bonus; 0: the paper's)."
    ),
    absorbing: bool | None = typer.Option(
        None, "--absorbing/--no-absorbing",
        help="DAC absorbing states for the discriminator term (docs/rewards.md; default off, the paper's GAIL).",
    ),
    num_envs: int | None = typer.Option(None, "--num-envs", help="Parallel sub-envs of the batched env."),
    rollout_steps: int | None = typer.Option(None, "--rollout-steps", help="Steps per sub-env per iteration."),
    eval_every: int | None = typer.Option(None, "--eval-every", help="Evaluate every this many env steps."),
    eval_episodes: int | None = typer.Option(None, "--eval-episodes", help="Episodes per evaluation."),
    checkpoint_every: int | None = typer.Option(
        None, "--checkpoint-every", help="Write the resumable checkpoint.pt every this many iterations (default 10)."
    ),
    threads: int | None = typer.Option(None, "--threads", help="torch threads for this run."),
    rollout_workers: int | None = typer.Option(
        None, "--rollout-workers",
        help="Step the envs in N worker processes (or Ray actors), --num-envs split over them (docs/scaling.md).",
    ),
    backend: str | None = typer.Option(
        None, "--backend", help="Where rollout workers run: local (processes here, default) | ray (a Ray cluster)."
    ),
    address: str | None = typer.Option(
        None, "--address", help="--backend ray: the cluster's HOST:PORT (default: RAY_ADDRESS, else Ray on this machine)."
    ),
    gamma: float | None = typer.Option(None, "--gamma", help="Discount of every reward term."),
    optimizer: str | None = typer.Option(
        None, "--optimizer", help="Policy optimiser: trpo (default, the paper's) | ppo."
    ),
    max_kl: float | None = typer.Option(None, "--max-kl", help="TRPO: KL bound delta (default 0.01)."),
    ppo_lr: float | None = typer.Option(None, "--ppo-lr", help="PPO: Adam learning rate of the actor (default 3e-4)."),
    ppo_epochs: int | None = typer.Option(None, "--ppo-epochs", help="PPO: passes over the batch per policy step (default 10)."),
    ppo_minibatch: int | None = typer.Option(None, "--ppo-minibatch", help="PPO: rows per gradient step (default 256)."),
    ppo_clip: float | None = typer.Option(None, "--ppo-clip", help="PPO: ratio clip range (default 0.2)."),
    ppo_target_kl: float | None = typer.Option(
        None, "--ppo-target-kl", help="PPO: stop a policy step above this approximate KL (default 0.05; 0: never)."
    ),
    label: str | None = typer.Option(None, "--label", help="The method's name in `mixgail report` (default: the algo)."),
    paper: bool = typer.Option(False, "--paper", help="The paper's settings of the method (-logD, no absorbing state, CoR in (0, 1), TRPO); contradicting options are refused."),
    quiet: bool = quiet_option(),
) -> None:
    """Train an imitation learner (GAIL, MixGAIL, gradient-affecting MixGAIL or BC)."""
    extra = {
        "reward_form": reward_form, "cor_form": cor_form, "cor_method": cor_method,
        "cor_offset": cor_offset, "absorbing": absorbing, "num_envs": num_envs,
        "rollout_steps": rollout_steps, "eval_every": eval_every, "eval_episodes": eval_episodes,
        "checkpoint_every": checkpoint_every,
        "torch_threads": threads, "label": label, "gamma": gamma,
        "rollout_workers": rollout_workers, "rollout_backend": backend,
        "optimizer": optimizer, "max_kl": max_kl, "ppo_lr": ppo_lr, "ppo_epochs": ppo_epochs,
        "ppo_minibatch": ppo_minibatch, "ppo_clip": ppo_clip, "ppo_target_kl": ppo_target_kl,
    }  # fmt: skip
    extra = {k: v for k, v in extra.items() if v is not None}
    if paper:
        if algo == "bc":
            raise MixgailError("--paper sets the adversarial methods' settings; bc has none of them")
        from mixgail.trainers.config import with_paper_settings

        extra = with_paper_settings(extra, lambda key, value: f"--{key.replace('_', '-')} {value}")
    run_training(
        TrainOptions(
            algo=algo, env=env, expert=expert, negative=negative, eta0=eta0,
            eta_schedule=eta_schedule, eta_decay=eta_decay, alpha=alpha, bc_epochs=bc_epochs,
            steps=steps, seed=seed, out=out, resume=resume, force=force, quiet=quiet,
            extra=tuple(extra.items()), address=address,
        )  # fmt: skip
    )
