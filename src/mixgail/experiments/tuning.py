"""`mixgail tune PRESET`: the same hyperparameter search for every method of a preset.

A comparison is only as good as its weakest baseline, so every method gets the same tuning
budget: each point of a grid (the full product of ``--grid KEY=V1,V2,...`` lists) runs every
method of the preset with the same seeds and env steps, and each method keeps its own best
point. A method can also search a space of its own (``--grid-for LABEL:KEY=V1,V2,...``, e.g.
MixGAIL's eta schedule beside the grid every method shares); then every method must have as
many points as every other, so that the budgets (points x seeds x env steps) are equal, or the
search is refused before anything runs. The criterion (``--criterion``, :data:`CRITERIA`) is by
default the IQM over seeds of the area under the scaled-performance curve (mean score over the
run: it rewards reaching the expert sooner and staying there); ``last3`` ranks by the IQM over
seeds of each run's mean of its last three evaluations instead (what a run kept at the end, for a
search whose question is stability: docs/discriminator.md); ties go to the earlier grid point.
Instead of a product, the shared points can be listed one by one (``--point KEY=V,KEY=V``,
``--point defaults`` for the defaults' point), e.g. to screen options one at a time. Keys that tell the preset's methods apart (its per-method
overrides, e.g. the paper's settings) are not searched: they are the methods.

Layout of a tuning directory::

    DIR/data/                         the datasets, shared by every grid point
    DIR/<point>/<method>/seed_<k>/    the runs (rerun the command to continue them)
    DIR/<point>/table.md, ...         each point's report
    DIR/tuning.md, tuning.json        every point's scores and each method's choice

Tuned on several dev envs at once (``--env`` repeated), every env runs the same points, seeds
and steps in ``DIR/<env>/`` (its own data and runs, laid out as above), and a method's point is
ranked by the mean over the envs of each env's IQM AUC (scaled performance is on one scale on
every env: 0 a random policy, 1 the expert). The budget counts every env.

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
from mixgail.experiments.datasets import check_expert_source, resolve_expert_source
from mixgail.experiments.presets import GENERIC_STEPS, TASK_SIZED, Preset
from mixgail.experiments.report import Report, write_report
from mixgail.experiments.runner import check_existing_runs, make_specs, planned_data, prepare_data
from mixgail.experiments.searches import SearchEntry
from mixgail.experiments.settings import values_read
from mixgail.experiments.stage import DEV, check_stage, claim_stage
from mixgail.experiments.statistics import iqm_estimate
from mixgail.experiments.sweep import RunResult, run_sweep

TUNING_FILE = "tuning.json"
CRITERIA = {
    "auc": "IQM AUC",
    "last3": "IQM mean of the last three evaluations",
}
"""How a method's grid points can be ranked (``--criterion``; see the module docstring): the
key of each point's score and its name in tuning.md."""
CRITERION = CRITERIA["auc"]
"""The default criterion's name."""
DEFAULTS_POINT = "defaults"
"""The name (directory and ``--point``) of the point that sets nothing: every setting its default."""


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


def listed_points(points: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Shared points given one by one (``--point``), checked: at least one, none twice (the
    empty point, every setting at its default, at most once).

    Raises:
        MixgailError: no point, or a point listed twice.
    """
    if not points:
        raise MixgailError("no --point given")
    seen = set()
    for point in points:
        key = json.dumps(point, sort_keys=True)
        if key in seen:
            raise MixgailError(f"--point {point_name(point)} is listed twice")
        seen.add(key)
    return [dict(p) for p in points]


def point_name(point: dict[str, Any]) -> str:
    """A directory name for a grid point: ``max_kl-0.02_disc_lr-0.0001`` (``defaults``: the
    point that sets nothing)."""
    if not point:
        return DEFAULTS_POINT

    def text(v: Any) -> str:
        raw = "-".join(str(x) for x in v) if isinstance(v, (list, tuple)) else str(v)
        return "".join(c if c.isalnum() or c in ".-" else "-" for c in raw)

    return "_".join(f"{key}-{text(value)}" for key, value in point.items())


def check_grid(preset: Preset, grid: dict[str, Sequence[Any]], overrides: dict[str, Any],
               points: Sequence[dict[str, Any]] | None = None) -> None:
    """Refuse a grid key (of ``grid``, or of the listed ``points``) that tells the preset's
    methods apart or that ``--set`` also gives: the rule of ``--set``
    (:func:`mixgail.experiments.settings.values_read`), so a key every method that reads it sets
    alike (Table II's eta schedule) is searched as it can be set."""
    if points is not None:
        if grid:
            raise MixgailError("give the shared points as --grid (their product) or as --point (one by one), not both")
        for key in dict.fromkeys(k for p in listed_points(points) for k in p):
            _check_key(preset, key, overrides)
        return
    for key in grid:
        _check_key(preset, key, overrides)
    grid_points(grid)


def _check_key(preset: Preset, key: str, overrides: dict[str, Any]) -> None:
    """Refuse one search key (see :func:`check_grid`)."""
    if len(values_read(preset, key)) > 1:
        raise MixgailError(f"--grid {key}: the preset's methods differ in it (it is what tells them apart), "
                           "so it is not tuned")
    if key in overrides:
        raise MixgailError(f"--grid {key}: also given by --set; drop one of them")


def method_spaces(preset: Preset, grid: dict[str, Sequence[Any]],
                  method_grids: dict[str, dict[str, Sequence[Any]]] | None = None,
                  points: Sequence[dict[str, Any]] | None = None) -> dict[str, list[dict[str, Any]]]:
    """Each method's grid points: the product of the shared ``grid`` (or the shared ``points``
    listed one by one) and its own ``method_grids[label]``, in that order.

    Raises:
        MixgailError: a key in both, a label not of the preset, no search at all, or methods
            with different numbers of points (unequal budgets).
    """
    method_grids = method_grids or {}
    unknown = set(method_grids) - {m.label for m in preset.methods}
    if unknown:
        raise MixgailError(f"--grid-for {', '.join(sorted(unknown))}: not a method of {preset.name}")
    shared = listed_points(points) if points is not None else None
    shared_keys = set(grid) | {k for p in shared or () for k in p}
    spaces = {}
    for m in preset.methods:
        own = dict(method_grids.get(m.label, {}))
        for key in set(own) & shared_keys:
            raise MixgailError(f"--grid-for {m.label}:{key}: also in the shared space (--grid or --point); drop one "
                               "of them")
        if shared is not None:
            spaces[m.label] = [{**p, **q} for p in shared for q in (grid_points(own) if own else [{}])]
        else:
            spaces[m.label] = grid_points({**grid, **own}) if (grid or own) else [{}]
    if all(method_points == [{}] for method_points in spaces.values()) and shared is None:
        raise MixgailError("the grid is empty: give at least one --grid KEY=V1,V2 or --grid-for LABEL:KEY=V1,V2")
    counts = {label: len(points) for label, points in spaces.items()}
    if len(set(counts.values())) > 1:
        listed = ", ".join(f"{label} {n}" for label, n in counts.items())
        raise MixgailError(f"the search spaces give the methods unequal budgets ({listed} configurations, each x the "
                           "same seeds and steps): give every method as many grid points")
    return spaces


def env_dir_name(env: str) -> str:
    """A directory name for an env id: ``mixgail/Racing-v0`` -> ``Racing-v0``."""
    return "".join(c if c.isalnum() or c in ".-" else "-" for c in env.split("/")[-1])


def run_tuning(
    preset: Preset | Sequence[Preset],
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
    method_grids: dict[str, dict[str, Sequence[Any]]] | None = None,
    points: Sequence[dict[str, Any]] | None = None,
    criterion: str = "auc",
) -> tuple[dict[str, Any], list[RunResult]]:
    """Run every method of ``preset`` at each of its grid points and choose each method's best.

    ``preset``: one preset, or the same preset on several dev envs (one per env; the choice is
    the best mean over them). ``grid``: the space every method shares; ``method_grids``: each
    method's own keys (see
    :func:`method_spaces`; every method gets the same number of points); ``points``: the shared
    points listed one by one instead of ``grid``'s product; ``criterion``: a key of
    :data:`CRITERIA`, what ranks a method's points. ``overrides``:
    settings shared by every run (``--set``); a grid key may not repeat one, nor be one of the
    preset's per-method keys. Tuning is a dev-stage search: it runs on dev draw 0's data, seeds
    and evaluation episodes and refuses a directory of another stage. Rerun with the same
    arguments, finished runs are skipped and unfinished ones resume (runs made with other
    settings are refused, or with ``force`` restarted). Returns the summary written to
    ``tuning.json`` and the runs' results.
    """
    out = Path(out)
    per_env = [preset] if isinstance(preset, Preset) else list(preset)
    # One budget for every env and method of a search: an env without a profile budget gets the
    # generic one here, not a budget sized from its expert (mixgail/experiments/budget.py).
    for index, p in enumerate(per_env):
        if p.steps == TASK_SIZED:
            log(f"{p.env}: no profile budget; tuning at {GENERIC_STEPS:,} env steps a run (--steps N sets it)")
            per_env[index] = replace(p, steps=GENERIC_STEPS)
    preset = per_env[0]
    if len({p.env for p in per_env}) != len(per_env):
        raise MixgailError("--env: an env is given twice")
    if any((p.name, p.steps, [m.label for m in p.methods]) != (preset.name, preset.steps, [m.label for m in preset.methods])
           for p in per_env):
        raise MixgailError("every env of a tuning runs the same preset, methods and steps")
    roots = {p.env: out / env_dir_name(p.env) if len(per_env) > 1 else out for p in per_env}
    if seeds <= 0:
        raise MixgailError(f"seeds must be > 0, got {seeds}")
    check_criterion(criterion)
    if grid or points is not None:
        check_grid(preset, grid, overrides or {}, points)
    for label, own in (method_grids or {}).items():
        for key in set(own) & set(overrides or {}):
            raise MixgailError(f"--grid-for {label}:{key}: also given by --set; drop one of them")
    spaces = method_spaces(preset, grid, method_grids, points)
    points = []  # every point any method runs, in order of first appearance: one report each
    for method_points in spaces.values():
        points += [p for p in method_points if p not in points]
    n = len(next(iter(spaces.values())))
    envs = ", ".join(p.env for p in per_env)
    log(f"tuning {preset.title if len(per_env) == 1 else preset.name + ' on ' + envs}: {n} grid point(s) per "
        f"method x {len(preset.methods)} methods x {seeds} seeds x {len(per_env)} env(s), "
        f"{preset.steps:,} env steps each")

    def specs_for(env_preset: Preset, data: dict) -> list:
        root = roots[env_preset.env]
        return [s for p in points for m in env_preset.methods if p in spaces[m.label]
                for s in make_specs(replace(env_preset, methods=(m,)), seeds, root / point_name(p), data,
                                    {**(overrides or {}), **p})]

    for p in per_env:
        check_stage(roots[p.env], DEV)
        check_expert_source(roots[p.env] / "data", p.env, resolve_expert_source(p.env, p.expert_source))
        check_existing_runs(specs_for(p, planned_data(p, roots[p.env])), force=force, log=log)
    specs = []
    for p in per_env:
        roots[p.env].mkdir(parents=True, exist_ok=True)
        claim_stage(roots[p.env], DEV)
        specs += specs_for(p, prepare_data(p, roots[p.env], log, progress=show_progress))
    results = run_sweep(specs, backend=backend, workers=workers, address=address, show_progress=show_progress, log=log)
    for r in results:
        if r.status == "failed":
            log(f"FAILED {r.run_dir}: {r.message}")
    for p in per_env:
        for q in points:
            if not (roots[p.env] / point_name(q)).is_dir():
                raise MixgailError(f"no run of {point_name(q)} on {p.env} started (see the FAILED lines above): "
                                   "nothing to choose from")
    reports = {p.env: [write_report(roots[p.env] / point_name(q), title=f"{p.title}, {point_name(q)}") for q in points]
               for p in per_env}
    if len(per_env) == 1:
        summary = summarise_tuning(preset, points, reports[preset.env], seeds, overrides or {}, spaces, out, criterion)
    else:
        summary = summarise_envs(per_env, points, reports, seeds, overrides or {}, spaces, out, criterion)
    atomic_write_text(out / TUNING_FILE, json.dumps(summary, indent=2) + "\n")
    atomic_write_text(out / "tuning.md", render_tuning(summary))
    return summary, results


def check_criterion(criterion: str) -> None:
    """Refuse a criterion that is not a key of :data:`CRITERIA`, in one line."""
    if criterion not in CRITERIA:
        raise MixgailError(f"--criterion {criterion!r}: not a criterion; known: {', '.join(CRITERIA)}")


def _method_scores(report: Report, label: str) -> dict[str, Any]:
    """One method's scores at one point: IQM AUC and final score with their CIs, the IQM of the
    runs' last-three means (``last3``) and how many seeds hold (docs/evaluation.md)."""
    stats, kept = report.statistics[label], report.stabilities(label)
    last3 = iqm_estimate([s.last_mean for s in kept])  # the report's "IQM last-3 score"
    return {
        "auc": stats["auc"].value, "auc_ci": [stats["auc"].low, stats["auc"].high],
        "final": stats["final"].value, "final_ci": [stats["final"].low, stats["final"].high],
        "last3": last3.value, "last3_ci": [last3.low, last3.high],
        "holds": sum(s.holds for s in kept), "seeds": len(report.runs[label]),
    }


def _best_points(rows: list[dict[str, Any]], labels: Sequence[str], criterion: str) -> dict[str, dict[str, Any]]:
    """Each method's point with the highest ``criterion`` score (ties: the earlier point)."""
    best = {}
    for label in labels:
        scored = [(row["scores"][label][criterion], -i, row) for i, row in enumerate(rows) if label in row["scores"]]
        if scored:
            best[label] = dict(max(scored, key=lambda t: (t[0], t[1]))[2]["point"])
    return best


def summarise_tuning(preset: Preset, points: list[dict[str, Any]], reports: list[Report], seeds: int,
                     overrides: dict[str, Any], spaces: dict[str, list[dict[str, Any]]] | None = None,
                     out: Path | None = None, criterion: str = "auc") -> dict[str, Any]:
    """Every point's scores per method (``reports[i]`` is ``points[i]``'s; :func:`_method_scores`),
    each method's best point by ``criterion``, and each method's search space, budget and search
    entry."""
    spaces = spaces or {m.label: points for m in preset.methods}
    rows = []
    for p, report in zip(points, reports, strict=True):
        scores = {m.label: _method_scores(report, m.label) for m in preset.methods if m.label in report.statistics}
        rows.append({"point": p, "dir": point_name(p), "scores": scores})
    best = _best_points(rows, [m.label for m in preset.methods], criterion)
    search = {}
    for m in preset.methods:
        keys = tuple(dict.fromkeys(k for p in spaces[m.label] for k in p))
        search[m.label] = SearchEntry(
            "tune", f"{preset.name} grid over {', '.join(keys)}", len(spaces[m.label]), seeds, preset.steps,
            (preset.env,), str(out / TUNING_FILE) if out is not None else TUNING_FILE, keys,
        ).to_dict()
    budgets = {label: entry["env_steps"] for label, entry in search.items()}
    return {
        "preset": preset.name, "env": preset.env, "title": preset.title, "steps": preset.steps, "seeds": seeds,
        "methods": [m.label for m in preset.methods],
        "grid_keys": list(dict.fromkeys(k for p in points for k in p)), "set": overrides,
        "criterion": CRITERIA[criterion], "criterion_key": criterion,
        "budget_env_steps_per_method": max(budgets.values()),
        "budget_env_steps": budgets, "stage": "dev",
        "spaces": {label: [dict(p) for p in method_points] for label, method_points in spaces.items()},
        "search": search, "points": rows, "best": best,
    }


def summarise_envs(per_env: list[Preset], points: list[dict[str, Any]], reports: dict[str, list[Report]],
                   seeds: int, overrides: dict[str, Any], spaces: dict[str, list[dict[str, Any]]],
                   out: Path, criterion: str = "auc") -> dict[str, Any]:
    """:func:`summarise_tuning` over several envs: each point's score for a method is the mean
    over the envs of each env's IQM AUC (final score, last-three mean; holds: their sum), each
    env's own figures beside it; the budget counts every env."""
    by_env = {p.env: summarise_tuning(p, points, reports[p.env], seeds, overrides, spaces, out, criterion)
              for p in per_env}
    first = by_env[per_env[0].env]
    rows = []
    for i, p in enumerate(points):
        scores = {}
        for label in first["methods"]:
            own = {env: s["points"][i]["scores"].get(label) for env, s in by_env.items()}
            if any(v is None for v in own.values()):
                continue
            mean = {key: float(sum(v[key] for v in own.values()) / len(own)) for key in ("auc", "final", "last3")}
            scores[label] = {
                "auc": mean["auc"], "auc_ci": None, "final": mean["final"], "final_ci": None,
                "last3": mean["last3"], "last3_ci": None, "holds": sum(v["holds"] for v in own.values()),
                "seeds": min(v["seeds"] for v in own.values()), "per_env": own,
            }
        rows.append({"point": p, "dir": point_name(p), "scores": scores})
    best = _best_points(rows, first["methods"], criterion)
    envs = tuple(p.env for p in per_env)
    search = {label: {**entry, "envs": list(envs), "env_steps": entry["env_steps"] * len(envs)}
              for label, entry in first["search"].items()}
    budgets = {label: entry["env_steps"] for label, entry in search.items()}
    return {
        **first, "env": ", ".join(envs), "envs": list(envs), "title": f"{per_env[0].name} on {', '.join(envs)}",
        "criterion": f"mean over the {len(envs)} envs of each env's {CRITERIA[criterion]}",
        "budget_env_steps_per_method": max(budgets.values()), "budget_env_steps": budgets, "search": search,
        "points": rows, "best": best,
    }


CRITERION_MEANING = {
    "auc": "mean scaled performance over the run, IQM over seeds",
    "last3": "mean scaled performance of the run's last three evaluations, IQM over seeds; the seeds that "
             "hold are given beside it",
}
"""What each criterion measures, in tuning.md's words."""


def render_tuning(summary: dict[str, Any]) -> str:
    """tuning.md: the search as it was run, every score by the criterion, each method's choice."""
    methods = summary["methods"]
    key = summary.get("criterion_key", "auc")
    lines = [
        f"# Tuning: {summary['title']}", "",
        f"Grid over {', '.join(summary['grid_keys'])}: {len(summary['points'])} point(s), each running every "
        f"method with {summary['seeds']} seed(s) x {summary['steps']:,} env steps"
        f"{' on each of ' + str(len(summary['envs'])) + ' envs' if summary.get('envs') else ''}, so every method had the same "
        f"budget: {summary['budget_env_steps_per_method']:,} env steps. Shared settings (--set): "
        f"{json.dumps(summary['set']) if summary['set'] else 'none'}. Criterion: the {summary['criterion']} "
        f"({CRITERION_MEANING[key]}; ties to the earlier point).", "",
        *_space_lines(summary),
        "| grid point | " + " | ".join(methods) + " |",
        "|---|" + "---|" * len(methods),
    ]
    for row in summary["points"]:
        cells = []
        for label in methods:
            s = row["scores"].get(label)
            mark = " **(chosen)**" if summary["best"].get(label) == row["point"] else ""
            cells.append(_score_cell(s, key) + mark if s else "no runs")
        lines.append(f"| `{row['dir']}` | " + " | ".join(cells) + " |")
    lines += ["", "Chosen settings per method:", ""]
    for label in methods:
        lines.append(f"- {label}: {json.dumps(summary['best'].get(label, {}))}")
    return "\n".join(lines) + "\n"


def _score_cell(score: dict[str, Any], key: str = "auc") -> str:
    """``0.512 [0.401, 0.620]`` (one env), or the mean with each env's own (several), of the
    criterion ``key``; with ``last3``, the seeds that hold after it (``, 2/3 hold``)."""
    if score.get(f"{key}_ci") is not None:
        cell = f"{score[key]:.3f} [{score[f'{key}_ci'][0]:.3f}, {score[f'{key}_ci'][1]:.3f}]"
    else:
        cell = f"{score[key]:.3f} (" + ", ".join(f"{env}: {v[key]:.3f}" for env, v in score["per_env"].items()) + ")"
    if key == "last3":
        total = sum(v["seeds"] for v in score["per_env"].values()) if "per_env" in score else score["seeds"]
        cell += f", {score['holds']}/{total} hold"
    return cell


def _space_lines(summary: dict[str, Any]) -> list[str]:
    """Each method's own search space, where the methods' spaces differ."""
    spaces = summary.get("spaces") or {}
    if len({json.dumps(points, sort_keys=True) for points in spaces.values()}) <= 1:
        return []
    lines = ["Each method's space (points x seeds x steps, the same count for every method):", ""]
    for label, points in spaces.items():
        keys = list(dict.fromkeys(k for p in points for k in p))
        lines.append(f"- {label}: {len(points)} point(s) over {', '.join(keys) or 'nothing'}")
    return lines + [""]


def _search_entry(summary: dict[str, Any], label: str, path: Path) -> SearchEntry:
    """The tuning's search entry for ``label`` (a tuning.json older than the entries: its grid)."""
    recorded = (summary.get("search") or {}).get(label)
    if recorded is not None:
        return replace(SearchEntry.from_dict(recorded, str(path)), where=str(path))
    points = summary.get("points") or []
    steps, seeds = int(summary.get("steps", 0)), int(summary.get("seeds", 0))
    keys = tuple(summary.get("grid_keys") or ())
    return SearchEntry("tune", f"{summary.get('preset')} grid over {', '.join(keys)}", len(points), seeds, steps,
                       (str(summary.get("env", "")),), str(path), keys)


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
    if summary.get("preset") != preset.tuned_preset:
        raise MixgailError(f"{path} tuned the preset {summary.get('preset')!r}, not {preset.tuned_preset!r}")
    if summary.get("stage", "dev") != "dev":
        raise MixgailError(f"{path}: a tuning must run on dev runs, this one ran on {summary.get('stage')!r}")
    best = summary["best"]
    source = {m.label: (m.label if m.tuned_from == "" else m.tuned_from) for m in preset.methods}
    missing = [label for label in source.values() if label is not None and not isinstance(best.get(label), dict)]
    if missing:
        raise MixgailError(f"{path} has no tuned settings for {', '.join(dict.fromkeys(missing))}")
    from mixgail.experiments.settings import typed_setting

    methods = []
    for m in preset.methods:
        if source[m.label] is None:  # a defaults column of the verdict: never tuned
            methods.append(m)
            continue
        chosen = {}
        for key, value in best[source[m.label]].items():
            if key in m.overrides:
                raise MixgailError(f"{path}: {m.label}'s tuned {key} would change what the method is")
            try:
                chosen[key] = typed_setting(key, value, f"{path}:")
            except KeyError:
                raise MixgailError(f"{path}: unknown setting {key!r}") from None
        methods.append(replace(m, overrides={**m.overrides, **chosen},
                               search=(_search_entry(summary, source[m.label], path),)))
    return replace(preset, methods=tuple(methods), tuned=True)
