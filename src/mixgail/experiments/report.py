"""`mixgail report DIR`: tables and plots from run directories alone.

A run directory is any folder under DIR holding ``config.json`` and ``progress.csv`` (written
by the trainers). Runs are grouped into methods by the config's ``label`` (falling back to
``algo``); each method's curves are the rows with a finite ``scaled_performance``. Nothing is
read but these files, so a report is reproducible from them.

Writes into DIR: ``table.md`` (the Table I-III columns, per-seed statistics and a summary of
each comparison with the GAIL baseline), ``table.csv`` and ``curves.png``.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mixgail.checkpoint import atomic_write_text
from mixgail.errors import MixgailError
from mixgail.experiments.metrics import (
    THRESHOLD,
    MethodSummary,
    hitting_time_ratio,
    probability_of_beating,
    summarise_method,
)


@dataclass
class Run:
    """One run directory's curve."""

    path: Path
    label: str
    algo: str
    seed: int
    budget: float
    scale_mode: str
    """How scaled performance was computed ("ratio" or "random-normalised")."""
    steps: np.ndarray
    """(K,) env steps of the evaluations."""
    scaled: np.ndarray
    """(K,) scaled performance at those steps."""


def read_run(path: Path) -> Run:
    """Read one run directory; MixgailError (naming the run) if a file is missing or corrupt."""
    try:
        config = json.loads((path / "config.json").read_text())
    except FileNotFoundError:
        raise MixgailError(f"{path}: no config.json") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise MixgailError(f"{path}: config.json is not valid JSON ({exc})") from None
    progress = path / "progress.csv"
    if not progress.exists():
        raise MixgailError(f"{path}: no progress.csv")
    try:
        with progress.open(newline="") as f:
            rows = list(csv.DictReader(f))
    except (UnicodeDecodeError, csv.Error) as exc:
        raise MixgailError(f"{path}: progress.csv is corrupt ({exc})") from None
    if not rows or "env_steps" not in rows[0] or "scaled_performance" not in rows[0]:
        raise MixgailError(f"{path}: progress.csv has no env_steps / scaled_performance columns")
    steps, scaled = [], []
    for line, row in enumerate(rows, start=2):
        try:
            step, value = float(row["env_steps"]), float(row["scaled_performance"] or "nan")
        except (TypeError, ValueError):
            raise MixgailError(f"{path}: progress.csv line {line} is corrupt") from None
        if math.isfinite(value):
            steps.append(step)
            scaled.append(value)
    if not steps:
        raise MixgailError(f"{path}: progress.csv has no evaluation yet")
    return Run(
        path=path,
        label=str(config.get("label") or config.get("algo", "run")),
        algo=str(config.get("algo", "")),
        seed=int(config.get("seed", 0)),
        budget=float(config.get("steps", steps[-1])),
        scale_mode=str((config.get("performance_scale") or {}).get("mode", "ratio")),
        steps=np.asarray(steps),
        scaled=np.asarray(scaled),
    )


def find_runs(root: Path) -> tuple[list[Run], list[str]]:
    """All readable runs under ``root`` and one warning line per unreadable one."""
    runs, warnings = [], []
    for config in sorted(root.rglob("config.json")):
        if _is_expert_run(config):
            continue  # an RL expert on the true reward (e.g. the negative-data source), not imitation
        try:
            runs.append(read_run(config.parent))
        except MixgailError as exc:
            warnings.append(str(exc))
    return runs, warnings


def _is_expert_run(config_path: Path) -> bool:
    try:
        return json.loads(config_path.read_text()).get("algo") in ("ppo", "trpo")
    except (OSError, ValueError, AttributeError):
        return False


def _fmt_steps(t: float | None, budget: float) -> str:
    if t is None or not math.isfinite(t):
        return f"> {budget:,.0f}"
    return f"{t:,.0f}"


@dataclass
class Report:
    summaries: list[MethodSummary]
    comparisons: list[dict[str, object]]
    warnings: list[str]
    runs: dict[str, list[Run]]
    short_runs: list[str] = field(default_factory=list)
    """Runs that stopped before their budget (kept in the table)."""


def build_report(root: str | Path, threshold: float = THRESHOLD) -> Report:
    """Summaries of every method under ``root`` and the comparisons with the GAIL baseline."""
    root = Path(root)
    if not root.is_dir():
        raise MixgailError(f"{root} is not a directory")
    runs, warnings = find_runs(root)
    if not runs:
        detail = f" ({len(warnings)} unreadable: {warnings[0]})" if warnings else ""
        raise MixgailError(f"no run directories with config.json and progress.csv under {root}{detail}")
    by_label: dict[str, list[Run]] = defaultdict(list)
    for run in runs:
        by_label[run.label].append(run)
    order = sorted(by_label, key=lambda lab: (by_label[lab][0].algo != "gail", lab))
    summaries = [
        summarise_method(lab, [(r.steps, r.scaled) for r in sorted(by_label[lab], key=lambda r: r.seed)], threshold)
        for lab in order
    ]
    short = [  # a run that stopped early shortens its method's averaged curve: say so
        f"{lab} seed {r.seed} stopped at {r.steps[-1]:,.0f} of {r.budget:,.0f} env steps "
        "(the seed-averaged curve ends there; its per-seed entry is counted to its own end)"
        for lab in order for r in by_label[lab] if len(r.steps) and r.steps[-1] < r.budget
    ]
    comparisons = []
    baselines = [s for s in summaries if by_label[s.label][0].algo == "gail"]
    if baselines:
        base = baselines[0]
        for s in summaries:
            if s is base:
                continue
            # Seeds that never hit are censored at their own budget: with them the ratio is a
            # bound (the true hitting time is later than the budget), which the text marks.
            censor = lambda m: [min(t, b) for t, b in zip(m.seed_hitting_times, m.seed_budgets)]  # noqa: E731
            ratio, interval = hitting_time_ratio(censor(s), censor(base))
            comparisons.append(
                {
                    "method": s.label,
                    "baseline": base.label,
                    "ratio": ratio,
                    "interval": interval,
                    "bound": _bound(s.median_hitting_time, base.median_hitting_time),
                    "p_beats": probability_of_beating(s.seed_hitting_times, base.seed_hitting_times),
                }
            )
    return Report(summaries, comparisons, warnings, dict(by_label), short)


def _bound(median: float, baseline_median: float) -> str:
    """"<=" when only the baseline's median is beyond the budget, ">=" the other way round,
    "n/a" when both are (nothing to compare), "" when both are observed."""
    if math.isinf(median) and math.isinf(baseline_median):
        return "n/a"
    if math.isinf(baseline_median):
        return "<="
    if math.isinf(median):
        return ">="
    return ""


def _ratio_text(c: dict) -> str:
    if c["bound"] == "n/a":
        return "n/a (neither median is within the budget)"
    r, (lo, hi) = c["ratio"], c["interval"]
    note = {"<=": " (an upper bound: the baseline's median is beyond the budget, counted at the budget)",
            ">=": " (a lower bound: this method's median is beyond the budget, counted at the budget)"}.get(c["bound"], "")
    return f"{c['bound']}{r:.2f} [{lo:.2f}, {hi:.2f}]{note}"


def render_markdown(report: Report, threshold: float = THRESHOLD) -> str:
    s = report.summaries
    lines = ["| | " + " | ".join(m.label for m in s) + " |", "|---|" + "---|" * len(s)]
    lines.append("| H.T. (steps), seed-averaged curve | " + " | ".join(_fmt_steps(m.hitting_time, m.budget) for m in s) + " |")
    lines.append("| Max reward | " + " | ".join(f"{m.max_reward:.3f}" for m in s) + " |")
    lines.append("| Final reward | " + " | ".join(f"{m.final_reward:.3f}" for m in s) + " |")
    lines.append("| Seeds reaching the threshold | " + " | ".join(f"{m.reached}/{m.seeds}" for m in s) + " |")
    lines.append(
        "| Median per-seed H.T. [95% CI] | "
        + " | ".join(
            f"{_fmt_steps(m.median_hitting_time, m.budget)} [{_fmt_steps(m.median_interval[0], m.budget)}, "
            f"{_fmt_steps(m.median_interval[1], m.budget)}]"
            for m in s
        )
        + " |"
    )
    lines.append(
        "| Per-seed H.T. | "
        + " | ".join(", ".join(_fmt_steps(t, b) for t, b in zip(m.seed_hitting_times, m.seed_budgets)) for m in s)
        + " |"
    )
    modes = {r.scale_mode for runs in report.runs.values() for r in runs}
    scaling = (
        "evaluation return / the expert data's mean return" if modes == {"ratio"}
        else "(R - R_random) / (R_expert - R_random), R_random a uniformly random policy's return"
        if modes == {"random-normalised"} else f"mixed definitions across runs ({', '.join(sorted(modes))})"
    )
    out = [
        f"Hitting time (H.T.): first env step at which scaled performance reaches {threshold:g}; "
        f"\"> N\" means never within the budget N. Scaled performance = {scaling}.",
        "",
        *lines,
    ]
    if report.comparisons:
        out += ["", "Comparisons with the GAIL baseline (per-seed hitting times; < 1 means faster than GAIL):", ""]
        for c in report.comparisons:
            out.append(
                f"- {c['method']} vs {c['baseline']}: hitting-time ratio (median / median) "
                f"{_ratio_text(c)}; P({c['method']} hits before {c['baseline']}) = {c['p_beats']:.2f}"
            )
    if report.warnings:
        out += ["", "Runs left out:", ""] + [f"- {w}" for w in report.warnings]
    if report.short_runs:
        out += ["", "Runs cut short:", ""] + [f"- {w}" for w in report.short_runs]
    return "\n".join(out) + "\n"


def render_csv(report: Report) -> str:
    buf = io.StringIO()
    writer = csv.writer(buf)
    writer.writerow(
        ["method", "seeds", "budget", "hitting_time", "max_reward", "final_reward", "reached",
         "median_hitting_time", "median_ci_low", "median_ci_high", "seed_hitting_times"]
    )
    for m in report.summaries:
        writer.writerow(
            [m.label, m.seeds, f"{m.budget:.0f}", "" if m.hitting_time is None else f"{m.hitting_time:.0f}",
             f"{m.max_reward:.6f}", f"{m.final_reward:.6f}", m.reached, m.median_hitting_time,
             m.median_interval[0], m.median_interval[1], ";".join(str(t) for t in m.seed_hitting_times)]
        )
    return buf.getvalue()


def write_report(root: str | Path, title: str | None = None, threshold: float = THRESHOLD) -> Report:
    """Build the report for ``root`` and write table.md, table.csv and curves.png into it."""
    from mixgail.experiments.plots import plot_curves

    root = Path(root)
    report = build_report(root, threshold)
    heading = f"# {title}\n\n" if title else ""
    atomic_write_text(root / "table.md", heading + render_markdown(report, threshold))
    atomic_write_text(root / "table.csv", render_csv(report))
    plot_curves(
        {label: [(r.steps, r.scaled) for r in runs] for label, runs in report.runs.items()},
        root / "curves.png", threshold=threshold, title=title,
    )
    return report
