"""`mixgail demo`, `mixgail experiment`, `mixgail report`."""

from __future__ import annotations

from pathlib import Path

import typer

from mixgail.cli.app import app
from mixgail.cli.console import quiet_option


@app.command()
def demo(
    quick: bool = typer.Option(False, "--quick", help="A smaller run (33 s instead of 89 s on a 2-core machine)."),
    out: Path = typer.Option(Path("runs/demo"), "--out", help="Output directory (reused: finished parts are skipped)."),
    workers: int = typer.Option(0, "--workers", help="Parallel runs (default: one per core)."),
    quiet: bool = quiet_option(),
) -> None:
    """The main job on RCCar-v0: scripted expert -> expert and negative datasets -> GAIL vs
    MixGAIL with BC pretraining over several seeds -> Table III, learning curves, drive GIFs."""
    from mixgail.experiments.demo import run_demo
    from mixgail.outputs import claim_output

    with claim_output(out, "directory"):  # reused, but never a file or a path under one
        run_demo(out, quick=quick, workers=workers or None, show_progress=not quiet)


@app.command()
def experiment(
    preset: str = typer.Argument(..., help="table1 | table2 | table3 (the paper's tables)."),
    env: str = typer.Option("mixgail/RCCar-v0", "--env", help="Env id."),
    seeds: int = typer.Option(5, "--seeds", help="Seeds per method."),
    steps: int = typer.Option(0, "--steps", help="Env steps per run (default: the env's preset budget)."),
    backend: str = typer.Option("local", "--backend", help="local (process pool) | ray."),
    address: str = typer.Option("", "--address", help="Ray cluster address (default: a local Ray instance)."),
    workers: int = typer.Option(0, "--workers", help="Local pool size (default: one per core)."),
    out: Path = typer.Option(..., "--out", help="Experiment directory (rerun to skip finished runs and resume)."),
    pairs: int = typer.Option(0, "--pairs", help="GAIL's expert pairs, the base every data size scales from (default: the env's; 48798 = the paper's TORCS sizes)."),
    settings: list[str] = typer.Option([], "--set", help="KEY=VALUE: a training setting for every run (e.g. cor_method=knn, max_kl=0.02); repeatable."),
    force: bool = typer.Option(False, "--force", help="Delete and rerun the runs in --out made with other settings (refused without it)."),
    paper: bool = typer.Option(False, "--paper", help="The paper's settings of the method for every run (see mixgail train --paper); a --set that contradicts them is refused."),
    quiet: bool = quiet_option(),
) -> None:
    """Run one of the paper's tables as a sweep and write its report."""
    from mixgail.envs.make import resolve_env_id
    from mixgail.experiments.presets import make_preset
    from mixgail.experiments.report import render_markdown
    from mixgail.experiments.runner import run_experiment
    from mixgail.experiments.sweep import BACKENDS
    from mixgail.errors import MixgailError
    from mixgail.outputs import check_output, claim_output

    if seeds <= 0:
        raise MixgailError(f"--seeds must be > 0, got {seeds}")
    if steps < 0:
        raise MixgailError(f"--steps must be > 0, got {steps}")
    if backend not in BACKENDS:
        raise MixgailError(f"unknown backend {backend!r}; known: {', '.join(BACKENDS)}")
    if pairs < 0 or pairs == 1:
        raise MixgailError(f"--pairs must be >= 2, got {pairs}")
    check_output(out, "directory")  # reused, but never a file or a path under one
    chosen = make_preset(preset, resolve_env_id(env), steps or None, pairs=pairs or None)
    overrides = parse_settings(settings, chosen)
    if paper:
        from mixgail.trainers.config import with_paper_settings

        overrides = with_paper_settings(overrides, lambda key, value: f"--set {key}={value}")
    with claim_output(out, "directory"):
        result, runs = run_experiment(chosen, seeds, out, backend=backend, address=address or None,
                                      workers=workers or None, show_progress=not quiet, force=force,
                                      overrides=overrides)  # fmt: skip
    typer.echo(render_markdown(result))
    failed = sum(r.status == "failed" for r in runs)
    if failed:
        raise MixgailError(f"{failed} run(s) failed twice; see the messages above (the report covers the rest)")


SET_BY_EXPERIMENT = {"label": "the preset", "algo": "the preset", "env": "--env", "steps": "--steps",
                     "seed": "--seeds", "expert": "the preset's data", "negative": "the preset's data",
                     "env_kwargs": "the preset"}
"""Training settings that `mixgail experiment --set` may not override, and what sets them."""


def parse_settings(items: list[str], preset) -> dict[str, object]:
    """``--set KEY=VALUE`` items as config overrides; VALUE is read as JSON (``0.02``, ``true``,
    ``[64, 64]``), else taken as a string (``knn``). Types are checked when the configs are built.

    Raises:
        MixgailError: not KEY=VALUE, an unknown key, or a key the experiment sets itself.
    """
    import dataclasses
    import json

    from mixgail.errors import MixgailError
    from mixgail.trainers.config import AdversarialConfig

    types = {f.name: str(f.type) for f in dataclasses.fields(AdversarialConfig)}
    known = set(types)
    per_method = {key for method in preset.methods for key in method.overrides}
    overrides: dict[str, object] = {}
    for item in items:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise MixgailError(f"--set takes KEY=VALUE, got {item!r}")
        if key not in known:
            raise MixgailError(f"--set {key}: unknown setting; known: {', '.join(sorted(known - set(SET_BY_EXPERIMENT)))}")
        if key in SET_BY_EXPERIMENT:
            raise MixgailError(f"--set {key}: set by {SET_BY_EXPERIMENT[key]}, not by --set")
        if key in per_method:
            raise MixgailError(f"--set {key}: the preset's methods differ in it, so one value for all would "
                               f"erase the comparison")
        try:
            value = json.loads(text)
        except ValueError:
            value = text
        overrides[key] = _typed(key, value, types[key])
    for method in preset.methods:  # every value checked now, before anything is made
        AdversarialConfig(**{**method.overrides, "algo": method.algo, **overrides})
    return overrides


def _typed(key: str, value: object, annotation: str) -> object:
    """``value`` as the config field's type (annotation text), or a one-line error."""
    from mixgail.errors import MixgailError

    def is_int(v: object) -> bool:
        return isinstance(v, int) and not isinstance(v, bool)

    if annotation == "float" and (is_int(value) or isinstance(value, float)):
        return float(value)
    if annotation == "int" and is_int(value):
        return value
    if annotation == "bool" and isinstance(value, bool):
        return value
    if annotation.startswith("str") and isinstance(value, str):
        return value
    if annotation.startswith("tuple[int") and isinstance(value, list) and value and all(is_int(v) for v in value):
        return tuple(value)
    raise MixgailError(f"--set {key}: expected {annotation}, got {value!r}")


@app.command()
def report(
    directory: Path = typer.Argument(..., help="A results directory (run directories with config.json and progress.csv)."),
    title: str = typer.Option("", "--title", help="Heading of table.md and the plot."),
) -> None:
    """Write table.md, table.csv and curves.png for the runs under DIRECTORY (files only)."""
    from mixgail.experiments.report import render_markdown, write_report

    result = write_report(directory, title=title or None)
    for warning in result.warnings:
        typer.echo(f"warning: left out {warning}", err=True)
    typer.echo(render_markdown(result))
    typer.echo(f"wrote {directory / 'table.md'}, {directory / 'table.csv'}, {directory / 'curves.png'}")
