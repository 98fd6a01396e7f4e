"""`mixgail tune PRESET`: the same hyperparameter search for every method of a preset.

A comparison is only as good as its weakest baseline, so every method gets the same tuning
budget: each point of a grid (the full product of ``--grid KEY=V1,V2,...`` lists) runs every
method of the preset with the same seeds and env steps, and each method keeps its own best
point. The criterion is the IQM over seeds of the area under the scaled-performance curve
(mean score over the run: it rewards reaching the expert sooner and staying there); ties go
to the earlier grid point. Keys that tell the preset's methods apart (its per-method
overrides, e.g. the paper's settings) are not searched: they are the methods.

Layout of a tuning directory::

    DIR/data/                         the datasets, shared by every grid point
    DIR/<point>/<method>/seed_<k>/    the runs (rerun the command to continue them)
    DIR/<point>/table.md, ...         each point's report
    DIR/tuning.md, tuning.json        every point's scores and each method's choice

``mixgail experiment PRESET --tuned DIR/tuning.json`` then runs the preset with each method's
chosen settings.
"""

from __future__ import annotations

import itertools
import json
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from mixgail.checkpoint import atomic_write_text
from mixgail.errors import MixgailError
from mixgail.experiments.presets import Preset
from mixgail.experiments.report import Report, write_report
from mixgail.experiments.runner import check_existing_runs, make_specs, planned_data, prepare_data
from mixgail.experiments.settings import values_read
from mixgail.experiments.sweep import RunResult, run_sweep

TUNING_FILE = "tuning.json"
CRITERION = "IQM AUC"
"""How a method's grid points are ranked (see the module docstring)."""


def grid_points(grid: dict[str, Sequence[Any]]) -> list[dict[str, Any]]:
    """The full product of ``grid`` in its order: {"a": [1, 2], "b": [3]} -> [{a:1,b:3}, {a:2,b:3}].

    Raises:
        MixgailError: an empty grid, a key without values, or a value listed twice.
    """
    if not grid:
        raise MixgailError("the grid is empty: give at least one --grid KEY=V1,V2")
    for key, values in grid.items():
        if not values:
            raise MixgailError(f"--grid {key}: no values")
        if len({json.dumps(v) for v in values}) != len(values):
            raise MixgailError(f"--grid {key}: a value is listed twice ({list(values)})")
    keys = list(grid)
    return [dict(zip(keys, combo)) for combo in itertools.product(*(grid[k] for k in keys))]


def point_name(point: dict[str, Any]) -> str:
    """A directory name for a grid point: ``max_kl-0.02_disc_lr-0.0001``."""
    def text(v: Any) -> str:
        raw = "-".join(str(x) for x in v) if isinstance(v, (list, tuple)) else str(v)
        return "".join(c if c.isalnum() or c in ".-" else "-" for c in raw)

    return "_".join(f"{key}-{text(value)}" for key, value in point.items())


def check_grid(preset: Preset, grid: dict[str, Sequence[Any]], overrides: dict[str, Any]) -> None:
    """Refuse a grid key that tells the preset's methods apart or that ``--set`` also gives: the
    rule of ``--set`` (:func:`mixgail.experiments.settings.values_read`), so a key every method
    that reads it sets alike (Table II's eta schedule) is searched as it can be set."""
    for key in grid:
        if len(values_read(preset, key)) > 1:
            raise MixgailError(f"--grid {key}: the preset's methods differ in it (it is what tells them apart), "
                               "so it is not tuned")
        if key in overrides:
            raise MixgailError(f"--grid {key}: also given by --set; drop one of them")
    grid_points(grid)


def run_tuning(
    preset: Preset,
    grid: dict[str, Sequence[Any]],
    seeds: int,
    out: str | Path,
    overrides: dict[str, Any] | None = None,
    backend: str = "local",
    address: str | None = None,
    workers: int | None = None,
    show_progress: bool = True,
    log: Callable[[str], None] = print,
    force: bool = False,
) -> tuple[dict[str, Any], list[RunResult]]:
    """Run every method of ``preset`` at every grid point and choose each method's best point.

    ``overrides``: settings shared by every run (``--set``); a grid key may not repeat one, nor
    be one of the preset's per-method keys. Rerun with the same arguments, finished runs are
    skipped and unfinished ones resume (runs made with other settings are refused, or with
    ``force`` restarted). Returns the summary written to ``tuning.json`` and the runs' results.
    """
    out = Path(out)
    if seeds <= 0:
        raise MixgailError(f"seeds must be > 0, got {seeds}")
    check_grid(preset, grid, overrides or {})
    points = grid_points(grid)
    out.mkdir(parents=True, exist_ok=True)
    log(f"tuning {preset.title}: {len(points)} grid point(s) x {len(preset.methods)} methods x {seeds} seeds, "
        f"{preset.steps:,} env steps each")
    planned = planned_data(preset, out)
    point_specs = [make_specs(preset, seeds, out / point_name(p), planned, {**(overrides or {}), **p}) for p in points]
    check_existing_runs([s for specs in point_specs for s in specs], force=force, log=log)
    data = prepare_data(preset, out, log, progress=show_progress)
    specs = [s for p in points for s in make_specs(preset, seeds, out / point_name(p), data, {**(overrides or {}), **p})]
    results = run_sweep(specs, backend=backend, workers=workers, address=address, show_progress=show_progress, log=log)
    for r in results:
        if r.status == "failed":
            log(f"FAILED {r.run_dir}: {r.message}")
    reports = [write_report(out / point_name(p), title=f"{preset.title}, {point_name(p)}") for p in points]
    summary = summarise_tuning(preset, points, reports, seeds, overrides or {})
    atomic_write_text(out / TUNING_FILE, json.dumps(summary, indent=2) + "\n")
    atomic_write_text(out / "tuning.md", render_tuning(summary))
    return summary, results


def summarise_tuning(preset: Preset, points: list[dict[str, Any]], reports: list[Report], seeds: int,
                     overrides: dict[str, Any]) -> dict[str, Any]:
    """Every point's IQM AUC and final score per method (``reports[i]`` is ``points[i]``'s), and
    each method's best point."""
    rows = []
    for p, report in zip(points, reports, strict=True):
        scores = {}
        for method in preset.methods:
            stats = report.statistics.get(method.label)
            if stats is None:
                continue
            scores[method.label] = {
                "auc": stats["auc"].value, "auc_ci": [stats["auc"].low, stats["auc"].high],
                "final": stats["final"].value, "final_ci": [stats["final"].low, stats["final"].high],
                "seeds": len(report.runs[method.label]),
            }
        rows.append({"point": p, "dir": point_name(p), "scores": scores})
    best: dict[str, dict[str, Any]] = {}
    for method in preset.methods:
        scored = [(row["scores"][method.label]["auc"], -i, row) for i, row in enumerate(rows)
                  if method.label in row["scores"]]
        if scored:
            best[method.label] = dict(max(scored, key=lambda t: (t[0], t[1]))[2]["point"])
    return {
        "preset": preset.name, "env": preset.env, "title": preset.title, "steps": preset.steps, "seeds": seeds,
        "methods": [m.label for m in preset.methods], "grid_keys": list(points[0]), "set": overrides,
        "criterion": CRITERION, "budget_env_steps_per_method": len(points) * seeds * preset.steps,
        "points": rows, "best": best,
    }


def render_tuning(summary: dict[str, Any]) -> str:
    """tuning.md: the search as it was run, every score, each method's choice."""
    methods = summary["methods"]
    lines = [
        f"# Tuning: {summary['title']}", "",
        f"Grid over {', '.join(summary['grid_keys'])}: {len(summary['points'])} point(s), each running every "
        f"method with {summary['seeds']} seed(s) x {summary['steps']:,} env steps, so every method had the same "
        f"budget: {summary['budget_env_steps_per_method']:,} env steps. Shared settings (--set): "
        f"{json.dumps(summary['set']) if summary['set'] else 'none'}. Criterion: the {summary['criterion']} "
        "(mean scaled performance over the run, IQM over seeds; ties to the earlier point).", "",
        "| grid point | " + " | ".join(methods) + " |",
        "|---|" + "---|" * len(methods),
    ]
    for row in summary["points"]:
        cells = []
        for label in methods:
            s = row["scores"].get(label)
            mark = " **(chosen)**" if summary["best"].get(label) == row["point"] else ""
            cells.append(f"{s['auc']:.3f} [{s['auc_ci'][0]:.3f}, {s['auc_ci'][1]:.3f}]{mark}" if s else "no runs")
        lines.append(f"| `{row['dir']}` | " + " | ".join(cells) + " |")
    lines += ["", "Chosen settings per method:", ""]
    for label in methods:
        lines.append(f"- {label}: {json.dumps(summary['best'].get(label, {}))}")
    return "\n".join(lines) + "\n"


def load_tuned(path: str | Path, preset: Preset) -> Preset:
    """``preset`` with each method's chosen settings from a ``tuning.json`` added to its
    overrides (``mixgail experiment --tuned``).

    Raises:
        MixgailError: the file is missing or corrupt, or was tuned for another preset, or
            lacks one of the preset's methods.
    """
    path = Path(path)
    try:
        summary = json.loads(path.read_text())
    except FileNotFoundError:
        raise MixgailError(f"{path}: no such file (run mixgail tune first)") from None
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise MixgailError(f"{path}: not a tuning.json ({exc})") from None
    if not isinstance(summary, dict) or not isinstance(summary.get("best"), dict):
        raise MixgailError(f"{path}: not a tuning.json (no 'best' settings)")
    if summary.get("preset") != preset.name:
        raise MixgailError(f"{path} tuned the preset {summary.get('preset')!r}, not {preset.name!r}")
    best = summary["best"]
    missing = [m.label for m in preset.methods if not isinstance(best.get(m.label), dict)]
    if missing:
        raise MixgailError(f"{path} has no tuned settings for {', '.join(missing)}")
    from mixgail.experiments.settings import typed_setting

    methods = []
    for m in preset.methods:
        chosen = {}
        for key, value in best[m.label].items():
            if key in m.overrides:
                raise MixgailError(f"{path}: {m.label}'s tuned {key} would change what the method is")
            try:
                chosen[key] = typed_setting(key, value, f"{path}:")
            except KeyError:
                raise MixgailError(f"{path}: unknown setting {key!r}") from None
        methods.append(replace(m, overrides={**m.overrides, **chosen}))
    return replace(preset, methods=tuple(methods))
