"""`mixgail experiment PRESET`: data -> runs (local pool or Ray) -> report.

Layout of an experiment directory::

    DIR/data/expert_<N>, negative_<N>, negative_source.json, undertrained_ppo/
    DIR/<method>/seed_<k>/   config.json, progress.csv, tb/, checkpoint.pt, policy.pt, done.json
    DIR/table.md, table.csv, curves.png
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from mixgail.errors import MixgailError
from mixgail.experiments.datasets import describe, expert_dataset, expert_source, negative_dataset
from mixgail.experiments.presets import DEFAULT_TRAIN, NEGATIVE_TRAIN_STEPS, Preset
from mixgail.experiments.report import Report, write_report
from mixgail.experiments.sweep import RunResult, RunSpec, run_sweep
from mixgail.trainers.config import AdversarialConfig


def prepare_data(
    preset: Preset, out: Path, log: Callable[[str], None] = print, progress: bool = False
) -> dict[tuple[str, int], Path]:
    """Make (or reuse) every dataset the preset's methods need; {(label, pairs): path}.
    ``progress``: a progress bar (or lines) on stderr for each collection and PPO run."""
    data_dir = out / "data"
    data_dir.mkdir(parents=True, exist_ok=True)
    paths: dict[tuple[str, int], Path] = {}
    source = expert_source(preset.env, data_dir, log=log, env_kwargs=preset.env_kwargs, progress=progress)
    for method in preset.methods:
        key = ("expert", method.expert_pairs)
        if key not in paths:
            paths[key] = expert_dataset(preset.env, method.expert_pairs, data_dir, policy=source, log=log,
                                        env_kwargs=preset.env_kwargs, progress=progress)
        if method.negative_pairs:
            key = ("negative", method.negative_pairs)
            if key not in paths:
                steps = NEGATIVE_TRAIN_STEPS.get(preset.env, 100_000)
                paths[key] = negative_dataset(
                    preset.env, method.negative_pairs, data_dir, steps, log=log, env_kwargs=preset.env_kwargs,
                    progress=progress,
                )
    for path in sorted(set(paths.values())):
        log("  " + describe(path))
    return paths


def make_specs(
    preset: Preset, seeds: int, out: Path, data: dict[tuple[str, int], Path], overrides: dict[str, Any] | None = None
) -> list[RunSpec]:
    """One RunSpec per (method, seed), configs fully resolved."""
    if seeds <= 0:
        raise MixgailError(f"seeds must be > 0, got {seeds}")
    specs = []
    for method in preset.methods:
        for seed in range(seeds):
            fields: dict[str, Any] = {**DEFAULT_TRAIN.get(preset.env, {}), **method.overrides, **(overrides or {})}
            fields.update(
                label=method.label, algo=method.algo, env=preset.env, steps=preset.steps, seed=seed,
                env_kwargs=dict(preset.env_kwargs),
                expert=str(data[("expert", method.expert_pairs)]),
                negative=str(data[("negative", method.negative_pairs)]) if method.negative_pairs else "",
            )
            config = AdversarialConfig(**fields)  # validates now, not in a worker
            specs.append(RunSpec(str(out / method.slug / f"seed_{seed}"), config.to_dict()))
    return specs


def run_experiment(
    preset: Preset,
    seeds: int,
    out: str | Path,
    backend: str = "local",
    address: str | None = None,
    workers: int | None = None,
    overrides: dict[str, Any] | None = None,
    show_progress: bool = True,
    log: Callable[[str], None] = print,
) -> tuple[Report, list[RunResult]]:
    """Run a preset end to end and write its report into ``out``."""
    out = Path(out)
    if seeds <= 0:
        raise MixgailError(f"seeds must be > 0, got {seeds}")
    out.mkdir(parents=True, exist_ok=True)
    log(preset.title)
    data = prepare_data(preset, out, log, progress=show_progress)
    specs = make_specs(preset, seeds, out, data, overrides)
    log(f"{len(specs)} runs ({len(preset.methods)} methods x {seeds} seeds, {preset.steps:,} env steps each) "
        f"on the {backend} backend")
    results = run_sweep(specs, backend=backend, workers=workers, address=address, show_progress=show_progress, log=log)
    failed = [r for r in results if r.status == "failed"]
    for r in failed:
        log(f"FAILED {r.run_dir}: {r.message}")
    report = write_report(out, title=preset.title)
    return report, results
