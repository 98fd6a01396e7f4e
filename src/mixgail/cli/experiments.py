"""`mixgail demo`, `mixgail experiment`, `mixgail report`."""

from __future__ import annotations

from pathlib import Path

import typer

from mixgail.cli.app import app
from mixgail.cli.console import quiet_option
from mixgail.experiments.settings import parse_grid, parse_settings


def _demo_quick_help() -> str:
    from mixgail.experiments.demo import MEASURED_LOAD, MEASURED_S as measured

    return (f"A smaller run on the RC car, which both methods learn to drive: the pipeline, not the comparison "
            f"({measured['quick']} s instead of {measured['default']} s on a 2-core machine, {MEASURED_LOAD}); "
            "written under OUT/quick.")


def _demo_env_help() -> str:
    from mixgail.experiments.demo import DEFAULT_ENV, DEMOS

    return f"The env of the demo: {' | '.join(DEMOS)} (default {DEFAULT_ENV}); another env writes under OUT/<env>."


@app.command()
def demo(
    quick: bool = typer.Option(False, "--quick", help=_demo_quick_help()),
    out: Path = typer.Option(Path("runs/demo"), "--out", help="Output directory (reused: finished parts are skipped)."),
    env: str = typer.Option("", "--env", help=_demo_env_help(), show_default=False),
    workers: int = typer.Option(0, "--workers", help="Parallel runs (default: one per core)."),
    quiet: bool = quiet_option(),
) -> None:
    """The main job: expert and negative demonstrations -> GAIL vs MixGAIL over several seeds ->
    table with CIs, learning curves, the drives as GIFs; on the built-in Racing-v0 by default."""
    from mixgail.experiments.demo import DEFAULT_ENV, demo_for, run_demo
    from mixgail.outputs import claim_output

    env = demo_for(env or DEFAULT_ENV).env  # an unknown env: a one-line error before anything is written
    with claim_output(out, "directory"):  # reused, but never a file or a path under one
        run_demo(out, quick=quick, workers=workers or None, show_progress=not quiet, env=env)


# Options shared by `experiment` and `tune` (one sweep each).
_ENV = typer.Option("mixgail/RCCar-v0", "--env", help="Env id.")
_STEPS = typer.Option(0, "--steps", help="Env steps per run (default: the env's preset budget).")
_BACKEND = typer.Option("local", "--backend", help="local (process pool) | ray.")
_ADDRESS = typer.Option("", "--address", help="Ray cluster address (default: a local Ray instance).")
_WORKERS = typer.Option(0, "--workers", help="Local pool size (default: one per core).")


def _check_sweep_options(seeds: int, steps: int, backend: str, pairs: int) -> None:
    """The one-line errors for the sweep options ``experiment`` and ``tune`` share."""
    from mixgail.errors import MixgailError
    from mixgail.experiments.sweep import BACKENDS

    if seeds <= 0:
        raise MixgailError(f"--seeds must be > 0, got {seeds}")
    if steps < 0:
        raise MixgailError(f"--steps must be > 0, got {steps}")
    if backend not in BACKENDS:
        raise MixgailError(f"unknown backend {backend!r}; known: {', '.join(BACKENDS)}")
    if pairs < 0 or pairs == 1:
        raise MixgailError(f"--pairs must be >= 2, got {pairs}")


_ENV_KWARGS_HELP = ("[ENV:]KEY=VALUE,...: keyword arguments of an env's constructor for its data and every run "
                    "(e.g. mixgail/Torcs-v0:track=e-track-2); repeatable, one per env; without ENV: the only --env.")


def env_kwargs_of(envs: list[str], items: list[str]) -> dict[str, dict]:
    """``--env-kwargs`` items as {env id: kwargs} for the resolved ``envs``, each checked by making
    the env once (an unknown keyword or a bad value: a one-line error before anything is written)."""
    import gymnasium as gym

    from mixgail.cli.options import _keywords
    from mixgail.envs.make import resolve_env_id
    from mixgail.errors import MixgailError

    out: dict[str, dict] = {}
    for item in items:
        head, sep, rest = item.partition(":")
        if sep and "=" not in head:  # ENV:KEY=VALUE,...
            env, text = resolve_env_id(head), rest
        elif len(envs) == 1:
            env, text = envs[0], item
        else:
            raise MixgailError(f"--env-kwargs {item!r}: name its env (ENV:KEY=VALUE,...) when there are several --env")
        if env not in envs:
            raise MixgailError(f"--env-kwargs {item!r}: {env} is not one of the --env ({', '.join(envs)})")
        if env in out:
            raise MixgailError(f"--env-kwargs: {env} is given twice")
        try:
            kwargs = _keywords(text)
        except ValueError as exc:
            raise MixgailError(f"--env-kwargs {item!r}: {exc}") from None
        try:
            gym.make(env, **kwargs).close()
        except MixgailError:
            raise
        except Exception as exc:  # the env's own complaint, in one line
            raise MixgailError(f"--env-kwargs {item!r}: {env} refuses them ({str(exc).splitlines()[0][:200]})") from None
        out[env] = kwargs
    return out


@app.command()
def experiment(
    preset: str = typer.Argument(..., help="table1 | table2 | table3 (the paper's tables) | matrix (GAIL vs MixGAIL with the defaults vs with the paper's settings) | verdict (the test stage's five columns, with --tuned) | when (MixGAIL (tuned) on late, middle, early and crash-window negatives vs GAIL (tuned), with --tuned; docs/results/when_protocol.md) | baselines (the benchmark of the field: GAIL, MixGAIL, 2IWIL, IC-GAIL, BC, DWBC, SafeDICE at their defaults on the same data; docs/baselines.md)."),
    env: str = _ENV,
    seeds: int = typer.Option(5, "--seeds", help="Seeds per method."),
    steps: int = _STEPS,
    backend: str = _BACKEND,
    address: str = _ADDRESS,
    workers: int = _WORKERS,
    out: Path = typer.Option(..., "--out", help="Experiment directory (rerun to skip finished runs and resume)."),
    pairs: int = typer.Option(0, "--pairs", help="GAIL's expert pairs, the base every data size scales from (default: the env's; 48798 = the paper's TORCS sizes)."),
    settings: list[str] = typer.Option([], "--set", help="KEY=VALUE: a training setting for every run (e.g. cor_method=knn, max_kl=0.02); repeatable."),
    force: bool = typer.Option(False, "--force", help="Delete and rerun the runs in --out made with other settings (refused without it)."),
    paper: bool = typer.Option(False, "--paper", help="The paper's settings of the method for every run (see mixgail train --paper); a --set that contradicts them is refused."),
    tuned: Path = typer.Option(None, "--tuned", help="A tuning.json written by mixgail tune for this preset: each method runs with its own chosen settings."),
    methods: str = typer.Option("", "--methods", help="LABEL,...: run only these methods of the preset (labels or directory names); the other methods' runs in --out are left as they are."),
    stage: str = typer.Option("dev", "--stage", help="dev (runs that make choices) | test (runs that judge them: fresh data, training seeds and evaluation episodes; needs --protocol). docs/evaluation.md, Stages."),
    draw: int = typer.Option(0, "--draw", help="The data draw (0-4) of the stage: other seeds for the expert, the negatives' PPO run and their collection."),
    protocol: Path = typer.Option(None, "--protocol", help="--stage test: the committed protocol file (docs/results/protocol.json) that plans this run."),
    expert_source: str = typer.Option("auto", "--expert-source", help="What makes the expert data: auto (the env's default: the scripted driver on RCCar-v0 and Racing-v0, a PPO expert trained on the true reward on Torcs-v0 and every other env) | scripted | ppo | PATH (a policy checkpoint of this env)."),
    env_kwargs: list[str] = typer.Option([], "--env-kwargs", help=_ENV_KWARGS_HELP),
    negative_source: str = typer.Option("late", "--negative-source", help="Which failing checkpoint of the under-trained PPO run makes the negatives: late (the furthest-driving one that still fails in half its episodes) | middle | early (the one that fails soonest) | PATH (a policy checkpoint of this env)."),
    negative_window: int = typer.Option(None, "--negative-window", help="Keep only the last K steps of each failing episode in the negative set (the steps that lead into the crash; default: whole episodes, as the paper)."),
    baseline: str = typer.Option("", "--baseline", help="The report's baseline, the column every other is compared with (a label of the preset; default: the one a previous report of --out used, else the first GAIL column)."),
    grad_steps: int = typer.Option(0, "--grad-steps", help="Gradient steps of the offline columns (BC, DWBC, SafeDICE; default: each method's own). --steps is the online columns' env-step budget; an offline column takes no env step to learn."),
    quiet: bool = quiet_option(),
) -> None:
    """Run one of the paper's tables (or the evidence matrix, or the baselines benchmark) as a
    sweep and write its report."""
    from mixgail.envs.make import resolve_env_id
    from mixgail.experiments.presets import (
        check_offline_settings,
        check_tuned_columns,
        make_preset,
        online_part,
        select_methods,
    )
    from mixgail.experiments.report import render_markdown
    from mixgail.experiments.runner import run_experiment
    from mixgail.experiments.stage import Draw
    from mixgail.errors import MixgailError
    from mixgail.outputs import check_output, claim_output

    _check_sweep_options(seeds, steps, backend, pairs)
    check_output(out, "directory")  # reused, but never a file or a path under one
    from mixgail.experiments.stage import STAGES

    if stage not in STAGES:  # the demo's stage is mixgail demo's own (stage.py, DEMO)
        raise MixgailError(f"--stage must be one of {', '.join(STAGES)}, got {stage!r}")
    chosen_draw = Draw(stage, draw)
    chosen_draw.train_seeds(seeds)  # the seed count fits the draw's block
    if stage == "test" and protocol is None:
        raise MixgailError("--stage test needs --protocol FILE: the committed protocol that plans the test runs")
    if stage != "test" and protocol is not None:
        raise MixgailError("--protocol applies to --stage test only")
    from dataclasses import replace

    from mixgail.experiments.datasets import resolve_expert_source, resolve_negative_source

    plan = None
    if protocol is not None:
        from mixgail.experiments.protocol import load_protocol

        plan = load_protocol(protocol)
        planned_env = plan.test_envs.get(resolve_env_id(env))
        if not steps and planned_env is not None:
            steps = planned_env.steps  # the protocol's budget, whatever the env's default becomes
    kwargs = env_kwargs_of([resolve_env_id(env)], env_kwargs).get(resolve_env_id(env), {})
    chosen = make_preset(preset, resolve_env_id(env), steps or None, env_kwargs=kwargs, pairs=pairs or None)
    resolve_expert_source(chosen.env, expert_source)  # an unknown value or another env's policy: refused now
    resolve_negative_source(chosen.env, negative_source)
    if negative_window is not None and negative_window < 1:
        raise MixgailError(f"--negative-window must be >= 1 step, got {negative_window}")
    if preset == "when" and (negative_source != "late" or negative_window is not None):
        raise MixgailError("the when preset's columns name their own negatives (late, middle, early, a crash window); "
                           "drop --negative-source / --negative-window")
    chosen = replace(chosen, expert_source=expert_source, negative_source=negative_source,
                     negative_window=negative_window)
    if paper and preset in ("matrix", "verdict", "when"):
        raise MixgailError(f"--paper does not apply to the {preset}: it already has a column with the paper's settings")
    if preset == "baselines" and (paper or tuned is not None):
        raise MixgailError(f"{'--paper' if paper else '--tuned'} does not apply to the baselines: every column runs "
                           "at the library's defaults (no method is searched)")
    if tuned is not None:
        from mixgail.experiments.tuning import load_tuned

        chosen = load_tuned(tuned, chosen)
    if methods:
        chosen = select_methods(chosen, methods.split(","))
    check_tuned_columns(chosen)
    chosen = _offline_budget(chosen, grad_steps, stage)
    # Malformed items (no KEY=) are left to parse_settings, whose message says what --set takes.
    check_offline_settings(chosen, [key.strip() for key, sep, _ in (i.partition("=") for i in settings) if sep])
    overrides = parse_settings(settings, online_part(chosen))
    labels = [m.label for m in chosen.methods]
    if baseline and baseline not in labels:
        raise MixgailError(f"--baseline {baseline!r} is not a column of {preset}; its columns: {', '.join(labels)}")
    planned = None
    if plan is not None:
        plan.check_run(chosen, chosen_draw, seeds)
        planned = plan.record()
    if paper:
        from mixgail.trainers.config import with_paper_settings

        overrides = with_paper_settings(overrides, lambda key, value: f"--set {key}={value}")
        for method in chosen.methods:  # a tuned setting may not contradict them either
            with_paper_settings(method.overrides, lambda key, value: f"--tuned {method.label}'s {key}={value}")
    with claim_output(out, "directory"):
        result, runs = run_experiment(chosen, seeds, out, backend=backend, address=address or None,
                                      workers=workers or None, show_progress=not quiet, force=force,
                                      overrides=overrides, draw=chosen_draw, protocol=planned,
                                      baseline=baseline or None)  # fmt: skip
    typer.echo(render_markdown(result))
    failed = sum(r.status == "failed" for r in runs)
    if failed:
        raise MixgailError(f"{failed} run(s) failed twice; see the messages above (the report covers the rest)")


def _offline_budget(chosen, grad_steps: int, stage: str):
    """``chosen`` with ``--grad-steps`` as its offline columns' budget; refused (one line) below 0,
    for a preset without offline columns, and on the test stage (its protocol plans env steps
    only, so an offline column runs at its method's default there)."""
    from dataclasses import replace

    from mixgail.errors import MixgailError
    from mixgail.experiments.presets import offline_columns

    if not grad_steps:
        return chosen
    if grad_steps < 0:
        raise MixgailError(f"--grad-steps must be > 0, got {grad_steps}")
    if not offline_columns(chosen):
        raise MixgailError("--grad-steps is the offline columns' budget (BC, DWBC, SafeDICE); the preset's columns "
                           f"are all online ({', '.join(m.label for m in chosen.methods)}): give --steps")
    if stage == "test":
        raise MixgailError("--grad-steps does not apply to --stage test: the protocol plans the budgets, and the "
                           "offline columns run at their methods' defaults")
    return replace(chosen, grad_steps=grad_steps)


@app.command()
def tune(
    preset: str = typer.Argument(..., help="The preset whose methods are tuned: table1 | table2 | table3 | matrix."),
    grid: list[str] = typer.Option([], "--grid", help="KEY=V1,V2,...: values to try for a training setting (e.g. max_kl=0.005,0.01,0.02); repeatable, the search is their full product."),
    grid_for: list[str] = typer.Option([], "--grid-for", help="LABEL:KEY=V1,V2,...: a search key of one method only (e.g. MixGAIL:eta_schedule=constant,conditional), beside --grid; every method must get as many grid points."),
    point: list[str] = typer.Option([], "--point", help="KEY=V,KEY=V,... or defaults: one shared point, instead of --grid's product; repeatable (e.g. a one-at-a-time screen: --point defaults --point disc_spectral_norm=true)."),
    criterion: str = typer.Option("auc", "--criterion", help="What chooses each method's point: auc (IQM area under the curve) | last3 (IQM mean of each run's last three evaluations: what it kept)."),
    envs: list[str] = typer.Option(["mixgail/RCCar-v0"], "--env", help="Env id; repeat it to tune on several dev envs at once (each point ranked by the mean of the envs' IQM AUCs)."),
    methods: str = typer.Option("", "--methods", help="LABEL,...: tune only these methods of the preset (e.g. GAIL,MixGAIL)."),
    seeds: int = typer.Option(3, "--seeds", help="Seeds per method and grid point."),
    steps: int = _STEPS,
    backend: str = _BACKEND,
    address: str = _ADDRESS,
    workers: int = _WORKERS,
    out: Path = typer.Option(..., "--out", help="Tuning directory (rerun to skip finished runs and resume)."),
    pairs: int = typer.Option(0, "--pairs", help="GAIL's expert pairs, the base every data size scales from (default: the env's)."),
    settings: list[str] = typer.Option([], "--set", help="KEY=VALUE: a setting shared by every run; repeatable."),
    force: bool = typer.Option(False, "--force", help="Delete and rerun the runs in --out made with other settings."),
    expert_source: str = typer.Option("auto", "--expert-source", help="What makes the expert data on every --env: auto (each env's default) | scripted | ppo | PATH (a policy checkpoint; one --env)."),
    env_kwargs: list[str] = typer.Option([], "--env-kwargs", help=_ENV_KWARGS_HELP),
    quiet: bool = quiet_option(),
) -> None:
    """The same search for every method of a preset: each grid point runs every method with the
    same seeds and steps, and each method keeps its best point (IQM AUC) in tuning.json, for
    mixgail experiment PRESET --tuned."""
    from mixgail.envs.make import resolve_env_id
    from mixgail.errors import MixgailError
    from mixgail.experiments.presets import make_preset
    from mixgail.experiments.settings import parse_method_grids, parse_points
    from mixgail.experiments.tuning import TUNING_FILE, check_criterion, check_grid, method_spaces, run_tuning
    from mixgail.outputs import check_output, claim_output

    _check_sweep_options(seeds, steps, backend, pairs)
    check_output(out, "directory")
    if preset in ("verdict", "when"):
        raise MixgailError(f"the {preset} preset is not tuned itself: its tuned columns take the choices of "
                           "mixgail tune matrix")
    if preset == "baselines":
        raise MixgailError("the baselines preset is not tuned: every column runs at the library's defaults")
    from dataclasses import replace

    from mixgail.experiments.datasets import resolve_expert_source

    kwargs = env_kwargs_of([resolve_env_id(e) for e in envs], env_kwargs)
    per_env = [make_preset(preset, resolve_env_id(e), steps or None, env_kwargs=kwargs.get(resolve_env_id(e)),
                           pairs=pairs or None) for e in envs]
    for one in per_env:
        resolve_expert_source(one.env, expert_source)  # refused now, before anything is written
    per_env = [replace(one, expert_source=expert_source) for one in per_env]
    if methods:
        from mixgail.experiments.presets import select_methods

        per_env = [select_methods(p, methods.split(",")) for p in per_env]
    chosen = per_env[0]
    check_criterion(criterion)
    searched = parse_grid(grid, chosen)
    listed = parse_points(point, chosen) if point else None
    own = parse_method_grids(grid_for, chosen)
    if not searched and not own and listed is None:
        raise MixgailError("give at least one --grid KEY=V1,V2,... (or --grid-for LABEL:KEY=V1,V2,..., or --point)")
    overrides = parse_settings(settings, chosen)
    if searched or listed is not None:
        check_grid(chosen, searched, overrides, listed)
    method_spaces(chosen, searched, own, listed)  # unequal budgets are refused before anything is written
    with claim_output(out, "directory"):
        summary, runs = run_tuning(per_env, searched, seeds, out, overrides=overrides, backend=backend,
                                   address=address or None, workers=workers or None, show_progress=not quiet,
                                   force=force, method_grids=own, points=listed, criterion=criterion)  # fmt: skip
    typer.echo((out / "tuning.md").read_text())
    typer.echo(f"wrote {out / 'tuning.md'} and {out / TUNING_FILE} (mixgail experiment {preset} --tuned {out / TUNING_FILE})")
    failed = sum(r.status == "failed" for r in runs)
    if failed:
        raise MixgailError(f"{failed} run(s) failed twice; see the messages above (the choice covers the rest)")


@app.command()
def report(
    directory: Path = typer.Argument(..., help="A results directory (run directories with config.json and progress.csv)."),
    title: str = typer.Option("", "--title", help="Heading of table.md and the plot."),
    baseline: str = typer.Option("", "--baseline", help="The column every other is compared with (default: the one a previous report used, else the first GAIL column), e.g. 'GAIL (tuned)' or 'BC'."),
) -> None:
    """Write table.md, table.csv and curves.png for the runs under DIRECTORY (files only)."""
    from mixgail.experiments.report import render_markdown, write_report

    result = write_report(directory, title=title or None, baseline=baseline or None)
    for warning in result.warnings:
        typer.echo(f"warning: left out {warning}", err=True)
    typer.echo(render_markdown(result))
    typer.echo(f"wrote {directory / 'table.md'}, {directory / 'table.csv'}, {directory / 'curves.png'}")


@app.command()
def summary(
    directories: list[Path] = typer.Argument(..., help="Experiment directories (one env each), e.g. the evidence matrix's."),
    out: Path = typer.Option(None, "--out", help="Also write the table to this markdown file."),
    pool: bool = typer.Option(False, "--pool", help="Pool data draws (one directory each) per env and over the envs, each draw a stratum; a verdict needs equal search budgets."),
    baseline: str = typer.Option("", "--baseline", help="--pool: the column every method is compared with (default: the first GAIL column), e.g. 'GAIL (tuned)'."),
    group: list[str] = typer.Option([], "--group", help="--pool: NAME=ENV,ENV,...: also pool these envs (e.g. unseen=Walker2d-v5,Ant-v5); repeatable. Default: one group of every env."),
) -> None:
    """One table over several experiments: every method's probability of improvement over GAIL
    (AUC and final score, 95% CIs), and MixGAIL against MixGAIL (paper) where both ran."""
    from mixgail.checkpoint import atomic_write_text
    from mixgail.errors import MixgailError
    from mixgail.experiments.summary import compare, compare_pooled, render_pooled, render_summary

    if out is not None and out.is_dir():
        raise MixgailError(f"--out {out} is a directory; give a file name (e.g. {out / 'summary.md'})")
    if not pool and (baseline or group):
        raise MixgailError("--baseline and --group apply to --pool only")
    if pool:
        groups = {}
        for item in group:
            name, sep, envs = item.partition("=")
            if not sep or not name.strip() or not envs.strip():
                raise MixgailError(f"--group takes NAME=ENV,ENV,..., got {item!r}")
            groups[name.strip()] = [e.strip() for e in envs.split(",") if e.strip()]
        text = render_pooled(compare_pooled(directories, baseline or None, groups or None))
    else:
        text = render_summary([c for d in directories for c in compare(d)])
    typer.echo(text)
    if out is not None:
        atomic_write_text(out, text)
        typer.echo(f"wrote {out}")
