"""`mixgail expert`: train a PPO or TRPO policy on the env's true reward."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import typer

from mixgail.cli.app import app
from mixgail.cli.console import console_progress, nothing_to_do, quiet_option, report_interrupt
from mixgail.errors import MixgailError
from mixgail.outputs import claim_output

if TYPE_CHECKING:
    from mixgail.trainers.rl import ExpertConfig


@app.command()
def expert(
    env: str = typer.Option(..., "--env", help="Env id: RCCar-v0, Racing-v0 or any Gymnasium env with Box actions."),
    algo: str = typer.Option("ppo", "--algo", help="Policy optimiser: ppo or trpo."),
    steps: int = typer.Option(..., "--steps", help="Training budget in env steps (summed over sub-envs)."),
    seed: int = typer.Option(0, "--seed", help="Seed of everything (sub-env i gets seed + i)."),
    out: Path = typer.Option(..., "--out", help="Run directory to write."),
    num_envs: int | None = typer.Option(None, "--num-envs", help="Parallel sub-envs (default: the env preset)."),
    rollout_steps: int | None = typer.Option(None, "--rollout-steps", help="Steps per sub-env per iteration."),
    checkpoint_every: int | None = typer.Option(
        None, "--checkpoint-every", help="Save checkpoints/policy_<env_steps>.pt every this many env steps (0: final only)."
    ),
    eval_every: int | None = typer.Option(
        None, "--eval-every", help="Evaluate on the true reward every this many env steps (0: at the end only)."
    ),
    eval_episodes: int | None = typer.Option(None, "--eval-episodes", help="Episodes per evaluation."),
    gamma: float | None = typer.Option(None, "--gamma", help="Discount (default: the env preset)."),
    threads: int = typer.Option(1, "--threads", help="torch threads for this run."),
    force: bool = typer.Option(False, "--force", help="Replace an existing run directory."),
    resume: bool = typer.Option(False, "--resume", help="Continue the run in --out from its state.pt."),
    quiet: bool = quiet_option(),
) -> None:
    """Train an expert with PPO or TRPO on the true reward; writes config.json, progress.csv,
    TensorBoard logs, checkpoints, policy.pt (final) and policy_best.pt (best evaluation).
    """
    from mixgail.envs.make import resolve_env_id
    from mixgail.trainers.rl import ExpertConfig

    if steps <= 0:
        raise MixgailError(f"--steps must be > 0, got {steps}")
    if resume and force:
        raise MixgailError("--resume and --force contradict each other")
    resolve_env_id(env)  # unknown env: fail before touching --out
    overrides = {
        "num_envs": num_envs,
        "rollout_steps": rollout_steps,
        "checkpoint_every": checkpoint_every,
        "eval_every": eval_every,
        "eval_episodes": eval_episodes,
        "gamma": gamma,
    }
    config = ExpertConfig.for_env(
        env, algo=algo, steps=steps, seed=seed, torch_threads=threads,
        **{k: v for k, v in overrides.items() if v is not None},
    )  # fmt: skip
    config.validate()
    with claim_output(out, "run", force=force, resume=resume, checkpoint="state.pt"):
        _train(config, out, resume, steps, quiet)


def _train(config: ExpertConfig, out: Path, resume: bool, steps: int, quiet: bool = False) -> None:
    """Train (or resume with the saved config and a new budget), holding --out's lock."""
    from mixgail.trainers.rl import STATE_KIND, ExpertConfig, train_expert

    if resume:
        from mixgail.checkpoint import load_checkpoint

        state = load_checkpoint(out / "state.pt", kind=STATE_KIND)
        saved = ExpertConfig.from_dict(state["config"])
        if (saved.env, saved.algo, saved.seed) != (config.env, config.algo, config.seed):
            raise MixgailError(f"{out} holds a run of {saved.env} / {saved.algo} / seed {saved.seed}; "
                               "resume it with the same --env, --algo and --seed")
        config = ExpertConfig.from_dict({**_asdict(saved), "steps": steps})
        done = int(state["env_steps"])
        if done >= steps:
            typer.echo(nothing_to_do(out, done, steps))
            return
    with report_interrupt(out, out / "state.pt", STATE_KIND), \
            console_progress(steps, f"expert {config.algo}", quiet) as progress:
        policy_path = train_expert(config, out, resume=resume, progress=progress)
    typer.echo(f"wrote {policy_path}")


def _asdict(config: object) -> dict:
    from dataclasses import asdict

    return asdict(config)  # type: ignore[call-overload]
