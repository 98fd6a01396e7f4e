"""`mixgail report DIR`: tables and plots from run directories alone.

A run directory is any folder under DIR holding ``config.json`` and ``progress.csv`` (written
by the trainers). Runs are grouped into methods by the config's ``label`` (falling back to
``algo``); each method's curves are the rows with a finite ``scaled_performance``. Nothing is
read but these files, so a report is reproducible from them. Runs evaluated on different
episodes (``eval_seeds`` in config.json) are not comparable, and the report refuses them.

Writes into DIR: ``table.md`` (the Table I-III columns, per-seed statistics, the IQM of the
final score and of the area under the curve with stratified-bootstrap CIs, the probability
of improvement over GAIL, the hitting-time comparison, and each seed's best evaluation beside
its last), ``table.csv``, ``curves.png`` (mean and 95% bootstrap CI of the mean),
``profile.png`` (performance profiles of the final score) and ``report.json`` (the title, so a
later ``mixgail report DIR`` keeps it).

An offline method's run (BC, DWBC, SafeDICE: mixgail/trainers/offline.py) takes no env step to
learn (its progress.csv says ``env_steps = 0``); its curve is over its gradient steps, which the
report reads from its config (an evaluation before the first step, then every ``eval_every``,
the last at ``steps``), so the published run, whose progress.csv keeps only the columns the
report reads, gives the same report. Its hitting times are in gradient steps and are not
compared with an online column's env steps; its curves go into ``curves_offline.png``.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import re
from collections import defaultdict
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from mixgail.checkpoint import atomic_write_text
from mixgail.errors import MixgailError
from mixgail.experiments.presets import is_offline, offline_label
from mixgail.experiments.metrics import (
    HOLD_FLOOR,
    HOLD_OF_BEST,
    LAST_EVALUATIONS,
    THRESHOLD,
    MethodSummary,
    Stability,
    hitting_time_ratio,
    probability_of_beating,
    stability,
    summarise_method,
)
from mixgail.experiments.searches import BUDGET_TOLERANCE, Ledger, read_ledger, unequal
from mixgail.experiments.stage import stage_of_eval_seed, stage_record
from mixgail.experiments.statistics import (
    Estimate,
    area_under_curve,
    iqm_estimate,
    probability_of_improvement_estimate,
)
from mixgail.experiments.twins import TWIN_FILE
from mixgail.trainers.factories import is_default_baseline
from mixgail.trainers.optimizers import OPTIMIZERS

_LAPS_COLUMN = "eval/progress_mean"
"""progress.csv's column of the evaluation episodes' mean distance driven, in laps (the racing
envs' ``progress`` info at each episode's end)."""

LEARNED = 0.5
"""A report in which no method's seed-averaged curve reaches this much of the expert ranks
nothing: it says that no method learned within the budget (docs/results/protocol.md)."""

REPORT_META = "report.json"
"""Written next to table.md: the report's title (kept by later ``mixgail report`` calls)."""
ENV_STEPS, GRADIENT_STEPS = "env steps", "gradient steps"
"""What a run's steps count: an online run's env steps, an offline run's gradient steps."""
REUSED_RUN = "reused.json"
"""A published run directory that holds this file instead of config.json and progress.csv is a
run stored once and reported in several folders (``mixgail publish``,
mixgail/experiments/publish.py): ``{"from": <the run directory holding the files, relative to
this one>, "why": <in words>}``. The report reads the files from there and counts the run here."""


@dataclass
class Run:
    """One run directory's curve."""

    path: Path
    label: str
    algo: str
    env: str
    """The env id from config.json ("" when it has none)."""
    seed: int
    budget: float
    scale: str
    """How scaled performance was computed, in words (from config.json)."""
    eval_seeds: tuple[int, ...] | None
    """The evaluation episodes' reset seeds (None: a run made before the protocol)."""
    steps: np.ndarray
    """(K,) env steps of the evaluations."""
    scaled: np.ndarray
    """(K,) scaled performance at those steps."""
    laps: np.ndarray | None = None
    """(K,) the evaluation episodes' mean distance driven, in laps (``eval/progress_mean``), or
    None where the env reports no progress."""
    unit: str = ENV_STEPS
    """What ``steps`` and ``budget`` count: :data:`ENV_STEPS`, or :data:`GRADIENT_STEPS` (an offline run)."""

    @property
    def best(self) -> int:
        """Index of the run's best evaluation (the first, on a tie)."""
        return int(np.argmax(self.scaled))

    @property
    def final(self) -> float:
        """Scaled performance at the run's last evaluation."""
        return float(self.scaled[-1])

    @property
    def auc(self) -> float:
        """Mean scaled performance over the run (area under its curve / its span)."""
        return area_under_curve(self.steps, self.scaled)


def run_files(path: Path) -> Path:
    """The directory that holds run ``path``'s config.json and progress.csv: ``path`` itself, or
    the run its :data:`REUSED_RUN` names (followed on where that one is a reference too).

    Raises:
        MixgailError: one line naming the reference: it is unreadable, it names no run (a
            dangling reference), it leads back to a run already passed (a cycle), or a
            directory holds both a reference and a config.json.
    """
    chain = [Path(os.path.abspath(path))]
    while (chain[-1] / REUSED_RUN).is_file():
        here = chain[-1]
        reference = path / REUSED_RUN if len(chain) == 1 else here / REUSED_RUN
        if (here / "config.json").exists():
            raise MixgailError(f"{reference}: the directory also holds a config.json; a run is one or the other")
        try:
            target = json.loads((here / REUSED_RUN).read_text())["from"]
        except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError) as exc:
            raise MixgailError(f"{reference}: not a reference to a run ({type(exc).__name__}: {exc})") from None
        if not isinstance(target, str) or not target:
            raise MixgailError(f"{reference}: \"from\" must name a run directory, got {target!r}")
        # Lexical, not resolved: a reference means the same path on any checkout.
        following = Path(os.path.normpath(here / target))
        if following in chain:
            loop = " -> ".join(str(p) for p in chain[chain.index(following):] + [following])
            raise MixgailError(f"{reference}: the references form a cycle ({loop})")
        if not (following / "config.json").is_file() and not (following / REUSED_RUN).is_file():
            raise MixgailError(f"{reference}: it reuses {target}, which holds no run (a dangling reference: "
                               f"{following} has no config.json)")
        chain.append(following)
    return path if len(chain) == 1 else chain[-1]


def read_run(path: Path) -> Run:
    """Read one run directory (a reused one's files from where its :data:`REUSED_RUN` points;
    the run keeps ``path``); MixgailError (naming the run) if a file is missing or corrupt."""
    files = run_files(path)
    try:
        config = json.loads((files / "config.json").read_text())
    except FileNotFoundError:
        raise MixgailError(f"{files}: no config.json") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise MixgailError(f"{files}: config.json is not valid JSON ({exc})") from None
    progress = files / "progress.csv"
    if not progress.exists():
        raise MixgailError(f"{files}: no progress.csv")
    try:
        with progress.open(newline="") as f:
            rows = list(csv.DictReader(f))
    except (UnicodeDecodeError, csv.Error) as exc:
        raise MixgailError(f"{files}: progress.csv is corrupt ({exc})") from None
    if not rows or "env_steps" not in rows[0] or "scaled_performance" not in rows[0]:
        raise MixgailError(f"{files}: progress.csv has no env_steps / scaled_performance columns")
    steps, scaled, laps = [], [], []
    for line, row in enumerate(rows, start=2):
        try:
            step, value = float(row["env_steps"]), float(row["scaled_performance"] or "nan")
            lap = float(row.get(_LAPS_COLUMN) or "nan")
        except (TypeError, ValueError):
            raise MixgailError(f"{files}: progress.csv line {line} is corrupt") from None
        if math.isfinite(value):
            steps.append(step)
            scaled.append(value)
            laps.append(lap)
    if not steps:
        raise MixgailError(f"{files}: progress.csv has no evaluation yet")
    algo = str(config.get("algo", ""))
    offline = is_offline(algo) and not any(float(row["env_steps"]) for row in rows)
    if offline:
        steps = offline_steps(config, rows, files)
    return Run(
        path=path,
        label=str(config.get("label") or (offline_label(algo) if offline else config.get("algo", "run"))),
        algo=str(config.get("algo", "")),
        env=str(config.get("env", "")),
        seed=int(config.get("seed", 0)),
        budget=float(config.get("steps", steps[-1])),
        scale=_scale_text(config),
        eval_seeds=tuple(int(x) for x in config["eval_seeds"]) if isinstance(config.get("eval_seeds"), list) else None,
        steps=np.asarray(steps),
        scaled=np.asarray(scaled),
        laps=np.asarray(laps) if np.isfinite(laps).any() else None,
        unit=GRADIENT_STEPS if offline else ENV_STEPS,
    )


def offline_steps(config: dict, rows: list[dict[str, str]], files: Path) -> list[float]:
    """The gradient steps of an offline run's K progress rows (every row is an evaluation): 0,
    then every ``eval_every``, the last at most ``steps``, from config.json, so that a published
    progress.csv without the step column gives the same curve; a progress.csv whose step column
    (``bc_steps`` / ``grad_steps``) says otherwise is refused (one line)."""
    try:
        every, budget = int(config["eval_every"]), int(config["steps"])
    except (KeyError, TypeError, ValueError):
        raise MixgailError(f"{files}: config.json of an offline run has no eval_every / steps") from None
    steps = [float(min(k * every, budget)) for k in range(len(rows))]
    for column in ("bc_steps", "grad_steps"):
        if column in rows[0] and [float(row[column]) for row in rows] != steps:
            raise MixgailError(f"{files}: progress.csv's {column} are not the evaluations every {every:,} of "
                               f"{budget:,} gradient steps that config.json implies")
    return steps


def _scale_text(config: dict) -> str:
    ref = config.get("score_reference")
    if isinstance(ref, dict):
        return (f"(R - R_random) / (R_expert - R_random) with R_expert = {ref.get('expert_return', math.nan):.6g} "
                f"and R_random = {ref.get('random_return', math.nan):.6g} ({ref.get('source', '?')} and uniformly "
                f"random actions on the same {ref.get('episodes', '?')} evaluation episodes)")
    old = (config.get("performance_scale") or {}).get("mode", "ratio")  # runs made before score references
    return ("R / (the expert data's mean return)" if old == "ratio"
            else "(R - R_random) / (R_expert - R_random), R_expert the expert data's mean return")


def check_same_protocol(runs: list[Run]) -> None:
    """Refuse to compare runs evaluated on different episodes (one line naming two of them)."""
    by_seeds: dict[tuple[int, ...] | None, list[Run]] = defaultdict(list)
    for run in runs:
        by_seeds[run.eval_seeds].append(run)
    if len(by_seeds) > 1:
        (a, runs_a), (b, runs_b) = list(by_seeds.items())[:2]
        describe = lambda seeds: "no recorded eval_seeds" if seeds is None else f"{len(seeds)} episodes from seed {seeds[0]}"  # noqa: E731
        stages = {stage_of_eval_seed(seeds[0]) for seeds in (a, b) if seeds}
        if len(stages) > 1:
            raise MixgailError(
                f"the report mixes stages: {runs_a[0].path} is a {stage_of_eval_seed(a[0])} run and {runs_b[0].path} "
                f"a {stage_of_eval_seed(b[0])} run (their evaluation episodes differ); report each stage separately"
            )
        raise MixgailError(
            f"runs were evaluated on different episodes, so their scores do not compare: {runs_a[0].path} "
            f"({describe(a)}) vs {runs_b[0].path} ({describe(b)}); report them separately"
        )


def is_experiment_dir(path: Path) -> bool:
    """Whether ``path`` holds an experiment of its own: its datasets (``data/``, made first by
    every ``mixgail experiment`` and demo) or its report (``report.json``, e.g. a tuning grid point)."""
    return (path / "data").is_dir() or (path / "report.json").is_file()


def _run_configs(root: Path) -> list[Path]:
    """The config.json files under ``root`` (a reused run's :data:`REUSED_RUN` in its place),
    not descending into nested experiments (a demo's ``quick/`` or other-env folders, tuning
    grid points): their runs share labels with this experiment's but not its settings, so
    mixing them would corrupt every statistic."""
    found = []
    for folder, subdirs, files in os.walk(root):
        here = Path(folder)
        subdirs[:] = sorted(d for d in subdirs if not is_experiment_dir(here / d))
        if "config.json" in files:
            found.append(here / "config.json")
        elif REUSED_RUN in files:
            found.append(here / REUSED_RUN)
    return sorted(found)


def _nested_experiments(root: Path) -> list[Path]:
    """The experiments inside ``root`` that a report of it leaves out (each holds its own runs)."""
    found = []
    for folder, subdirs, _ in os.walk(root):
        here = Path(folder)
        for d in sorted(subdirs):
            if is_experiment_dir(here / d) and _run_configs(here / d):
                found.append(here / d)
        subdirs[:] = sorted(d for d in subdirs if not is_experiment_dir(here / d))
    return found


def find_runs(root: Path) -> tuple[list[Run], list[str]]:
    """All readable runs under ``root`` (nested experiments left out) and one warning line per
    unreadable one."""
    runs, warnings = [], []
    for config in _run_configs(root):
        # A broken reference is refused, not left out: it is a publishing fault, not a run in progress.
        if _is_expert_run(run_files(config.parent) / "config.json"):
            continue  # an RL expert on the true reward (e.g. the negative-data source), not imitation
        try:
            runs.append(read_run(config.parent))
        except MixgailError as exc:
            warnings.append(str(exc))
    return runs, warnings


def _distinct_labels(runs: list[Run], root: Path) -> list[Run]:
    """``runs`` with a label shared by runs of different method folders made distinct by the
    folder (``MixGAIL (mixgail-const)``): variants of one method run with ``--set`` keep the
    method's label, and one column over all of them would mix their settings."""
    folders: dict[str, set[Path]] = defaultdict(set)
    for run in runs:
        folders[run.label].add(run.path.parent)

    def name(folder: Path, label: str) -> str:
        # The folder's name where that tells the label's folders apart, else its path under root.
        names = [f.name for f in folders[label]]
        return folder.name if names.count(folder.name) == 1 else (folder.relative_to(root).as_posix() or root.name)

    return [replace(run, label=f"{run.label} ({name(run.path.parent, run.label)})")
            if len(folders[run.label]) > 1 else run for run in runs]


def _is_expert_run(config_path: Path) -> bool:
    try:
        return json.loads(config_path.read_text()).get("algo") in OPTIMIZERS  # an expert's algo is its optimiser
    except (OSError, ValueError, AttributeError):
        return False


_RATIO_LABEL = re.compile(r"(\d+):(\d+)")


def _column_key(label: str, algo: str, offline: bool = False) -> tuple:
    """Where a method's column goes: the default baseline's (GAIL) first, then Table II's expert:negative ratios in the
    paper's order (the larger expert share first: 8:2, 7:3, 5:5), then the rest by label, the
    ``offline`` columns (runs over gradient steps) after the online ones."""
    ratio = _RATIO_LABEL.match(label)
    share = -int(ratio[1]) / (int(ratio[1]) + int(ratio[2])) if ratio and int(ratio[1]) + int(ratio[2]) else 0.0
    return (not is_default_baseline(algo), offline, ratio is None, share, label)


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
    statistics: dict[str, dict[str, Estimate]] = field(default_factory=dict)
    """Per method: ``final`` and ``auc``, the IQM over seeds with its 95% bootstrap CI."""
    stage: dict | None = None
    """The experiment's ``stage.json`` (stage, draw, seeds, protocol); None: none recorded."""
    ledger: Ledger | None = None
    """The experiment's search ledger (``search.json``); None: none recorded."""

    @property
    def learned(self) -> bool:
        """Whether any method's seed-averaged curve passed :data:`LEARNED` of the expert."""
        return any(m.max_reward >= LEARNED for m in self.summaries)

    @property
    def twins(self) -> dict[str, str]:
        """{column: the column whose runs it copies}: columns whose runs are copies of another
        column's identical runs (``twin_of.json``, mixgail/experiments/twins.py)."""
        found = {}
        for label, runs in self.runs.items():
            for run in runs:
                try:
                    note = json.loads((run.path / TWIN_FILE).read_text())
                except (OSError, ValueError):
                    continue
                if isinstance(note, dict):
                    found[label] = str(note.get("label", ""))
        return found

    def search_budget(self, label: str) -> int | None:
        """A column's search budget in env steps (None: not recorded)."""
        return None if self.ledger is None else self.ledger.budget(label)

    def stabilities(self, label: str, threshold: float = THRESHOLD) -> list[Stability]:
        """Whether each of ``label``'s seeds kept what it reached (:func:`~mixgail.experiments.metrics.stability`)."""
        return [stability(r.scaled, threshold) for r in self.runs[label]]


def build_report(root: str | Path, threshold: float = THRESHOLD, baseline: str | None = None) -> Report:
    """Summaries of every method under ``root`` and the comparisons with the baseline: the column
    labelled ``baseline``, or (None) the first GAIL column."""
    root = Path(root)
    if not root.is_dir():
        raise MixgailError(f"{root} is not a directory")
    runs, warnings = find_runs(root)
    if not runs:
        detail = f" ({len(warnings)} unreadable: {warnings[0]})" if warnings else ""
        nested = _nested_experiments(root)
        if nested and not warnings:  # e.g. a demo's --quick or another env's folder
            detail = (f"; it holds the experiment(s) {', '.join(str(p) for p in nested[:4])}"
                      f"{' ...' if len(nested) > 4 else ''}: report one of them (mixgail report {nested[0]})")
        raise MixgailError(f"no run directories with config.json and progress.csv under {root}{detail}")
    check_same_protocol(runs)
    by_label: dict[str, list[Run]] = defaultdict(list)
    for run in _distinct_labels(runs, root):
        by_label[run.label].append(run)
    order = sorted(by_label, key=lambda lab: _column_key(lab, by_label[lab][0].algo,
                                                         by_label[lab][0].unit == GRADIENT_STEPS))
    summaries = [
        summarise_method(lab, [(r.steps, r.scaled) for r in sorted(by_label[lab], key=lambda r: r.seed)], threshold)
        for lab in order
    ]
    short = [  # a run that stopped early shortens its method's averaged curve: say so
        f"{lab} seed {r.seed} stopped at {r.steps[-1]:,.0f} of {r.budget:,.0f} env steps "
        "(the seed-averaged curve ends there; its per-seed entry is counted to its own end)"
        for lab in order for r in by_label[lab] if len(r.steps) and r.steps[-1] < r.budget
    ]
    for lab in order:
        by_label[lab].sort(key=lambda r: r.seed)
    statistics = {
        lab: {
            "final": iqm_estimate([r.final for r in by_label[lab]]),
            "auc": iqm_estimate([r.auc for r in by_label[lab]]),
        }
        for lab in order
    }
    comparisons = []
    if baseline is not None and baseline not in by_label:
        raise MixgailError(f"--baseline {baseline!r} is not a column of {root}; its columns: {', '.join(order)}")
    baselines = ([s for s in summaries if s.label == baseline] if baseline is not None
                 else [s for s in summaries if is_default_baseline(by_label[s.label][0].algo)])
    if baselines:
        base = baselines[0]
        for s in summaries:
            if s is base:
                continue
            # Seeds that never hit are censored at their own budget: with them the ratio is a
            # bound (the true hitting time is later than the budget), which the text marks.
            censor = lambda m: [min(t, b) for t, b in zip(m.seed_hitting_times, m.seed_budgets)]  # noqa: E731
            ratio, interval = hitting_time_ratio(censor(s), censor(base))
            units = (by_label[s.label][0].unit, by_label[base.label][0].unit)
            comparisons.append(
                {
                    "method": s.label,
                    "baseline": base.label,
                    **({"units": units} if units[0] != units[1] else {}),
                    "ratio": ratio,
                    "interval": interval,
                    "bound": _bound(s.median_hitting_time, base.median_hitting_time),
                    "p_beats": probability_of_beating(s.seed_hitting_times, base.seed_hitting_times),
                    # Probability of improvement (Agarwal et al. 2021) on the final score and on
                    # the area under the curve (speed), with stratified-bootstrap CIs.
                    "poi_final": probability_of_improvement_estimate(
                        [r.final for r in by_label[s.label]], [r.final for r in by_label[base.label]]
                    ),
                    # An AUC over gradient steps is not one over env steps: none across the units.
                    "poi_auc": None if units[0] != units[1] else probability_of_improvement_estimate(
                        [r.auc for r in by_label[s.label]], [r.auc for r in by_label[base.label]]
                    ),
                }
            )
    runs_in_order = {lab: by_label[lab] for lab in order}  # the plots' legends follow the table's columns
    return Report(summaries, comparisons, warnings, runs_in_order, short, statistics,
                  stage=stage_record(root), ledger=read_ledger(root))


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


def _auc_cell(c: dict) -> str:
    """The probability of improvement on the AUC, or why there is none (the two columns' AUCs are
    over different units: gradient steps and env steps)."""
    return c["poi_auc"].text(2) if c["poi_auc"] is not None else f"n/a ({c['units'][0]} vs {c['units'][1]})"


def _ratio_text(c: dict) -> str:
    if "units" in c:
        return f"n/a ({c['method']} counts {c['units'][0]}, {c['baseline']} {c['units'][1]})"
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
    scales = sorted({r.scale for runs in report.runs.values() for r in runs})
    scaling = scales[0] if len(scales) == 1 else "differs between runs (" + "; ".join(scales) + ")"
    all_runs = [r for runs in report.runs.values() for r in runs]
    seeds = all_runs[0].eval_seeds
    protocol = (
        f"every evaluation plays the same {len(seeds)} episodes (reset seeds {seeds[0]}..{seeds[-1]}) for every "
        "run, seed and method" if seeds else "evaluation episodes not recorded (runs made before the fixed protocol)"
    )
    out = [
        *_stage_lines(report),
        *([] if report.learned else [
            f"**No method learned within the budget**: no method's seed-averaged curve reaches {LEARNED:g} of the "
            "expert, so the comparisons below rank nothing.", ""]),
        *[f"{twin}'s runs are copies of {source}'s: the same settings, data and seeds, so the same runs, "
          "trained once (twin_of.json in each run)." for twin, source in report.twins.items()],
        *([""] if report.twins else []),
        f"Scaled performance = {scaling}; {protocol}. Hitting time (H.T.): first env step at which scaled "
        f"performance reaches {threshold:g}; \"> N\" means never within the budget N.",
        "",
        *_offline_lines(report),
        *lines,
    ]
    if report.statistics:
        out += [
            "", "## IQM", "",
            "Interquartile mean over seeds with a 95% stratified-bootstrap CI (Agarwal et al. 2021). Final: "
            "scaled performance at the last evaluation; AUC: mean scaled performance over the whole run "
            "(area under the curve / budget), which rewards reaching the expert sooner.",
            "",
            "| | " + " | ".join(m.label for m in s) + " |", "|---|" + "---|" * len(s),
            "| IQM final score | " + " | ".join(report.statistics[m.label]["final"].text() for m in s) + " |",
            "| IQM AUC | " + " | ".join(report.statistics[m.label]["auc"].text() for m in s) + " |",
        ]
        out += _stability_lines(report, threshold)
    if report.comparisons:
        out += [
            "", "## Probability of improvement", "",
            "P(a random seed of the method scores above a random seed of the baseline; ties 1/2), with a 95% "
            "stratified-bootstrap CI; 0.5 = no difference.",
            "",
            "| method vs baseline | on the final score | on the AUC |", "|---|---|---|",
        ]
        if report.ledger is None:
            for c in report.comparisons:
                out.append(f"| {c['method']} vs {c['baseline']} | {c['poi_final'].text(2)} | {_auc_cell(c)} |")
        else:
            out[-2:] = ["| method vs baseline | on the final score | on the AUC | search budgets (env steps) |",
                        "|---|---|---|---|"]
            for c in report.comparisons:
                out.append(f"| {c['method']} vs {c['baseline']} | {c['poi_final'].text(2)} | {_auc_cell(c)} "
                           f"| {_budget_cell(report, c['method'], c['baseline'])} |")
            out += _search_lines(report)
        out += ["", "## Hitting times", "",
                "Comparisons with the GAIL baseline (per-seed hitting times; < 1 means faster than GAIL):", ""]
        for c in report.comparisons:
            beats = "" if "units" in c else f"; P({c['method']} hits before {c['baseline']}) = {c['p_beats']:.2f}"
            out.append(f"- {c['method']} vs {c['baseline']}: hitting-time ratio (median / median) {_ratio_text(c)}{beats}")
    out += _peak_and_final(report)
    if report.warnings:
        out += ["", "Runs left out:", ""] + [f"- {w}" for w in report.warnings]
    if report.short_runs:
        out += ["", "Runs cut short:", ""] + [f"- {w}" for w in report.short_runs]
    return "\n".join(out) + "\n"


def _offline_lines(report: Report) -> list[str]:
    """Where offline columns are in the table: what their steps count, and each column's budget."""
    units = {label: runs[0].unit for label, runs in report.runs.items()}
    offline = [label for label, unit in units.items() if unit == GRADIENT_STEPS]
    if not offline:
        return []
    budgets = " | ".join(f"{m.budget:,.0f} {units[m.label]}" + (", 0 env steps" if units[m.label] == GRADIENT_STEPS else "")
                         for m in report.summaries)
    return [f"{', '.join(offline)}: offline, trained on the datasets alone with 0 env steps (the env is played by "
            "the evaluation only); their steps, hitting times and AUC are over their gradient steps, not comparable "
            "with the online columns' env steps, and curves.png (over env steps) does not draw them.", "",
            "| | " + " | ".join(m.label for m in report.summaries) + " |", "|---|" + "---|" * len(report.summaries),
            f"| Training budget | {budgets} |", ""]


def _stability_lines(report: Report, threshold: float) -> list[str]:
    """Whether each method's seeds kept what they reached (docs/evaluation.md, "Stability")."""
    s = report.summaries
    per = {m.label: report.stabilities(m.label, threshold) for m in s}

    def holds(label: str) -> str:
        runs = per[label]
        return f"{sum(x.holds for x in runs)}/{len(runs)} (of {sum(x.hit for x in runs)} that reached {threshold:g})"

    return [
        "", "## Stability", "",
        f"A seed holds when it reached {threshold:g}, its final score is at least {HOLD_OF_BEST:g} x its best and no "
        f"evaluation after its first hit falls below {HOLD_FLOOR:g}; the drop is best - final; the last-"
        f"{LAST_EVALUATIONS} score is the mean of each seed's last {LAST_EVALUATIONS} evaluations (IQM over seeds, "
        "95% CI), a final that is not the luck of one evaluation.",
        "",
        "| | " + " | ".join(m.label for m in s) + " |", "|---|" + "---|" * len(s),
        "| Seeds that hold | " + " | ".join(holds(m.label) for m in s) + " |",
        "| Median drop, best to final | " + " | ".join(
            f"{float(np.median([x.drop for x in per[m.label]])):.3f}" for m in s) + " |",
        "| IQM last-3 score | " + " | ".join(
            iqm_estimate([x.last_mean for x in per[m.label]]).text() for m in s) + " |",
    ]


def _stage_lines(report: Report) -> list[str]:
    """The stage line at the top of a report whose experiment recorded one."""
    if not report.stage:
        return []
    stage, draw = report.stage.get("stage"), report.stage.get("draw")
    protocol = report.stage.get("protocol") or {}
    text = f"Stage: **{stage}**, data draw {draw}"
    if protocol:
        text += f"; protocol {protocol.get('name')} ({protocol.get('file')}, commit {str(protocol.get('commit'))[:12]})"
    if stage == "dev":
        text += "; dev runs make choices and are not a test of them (docs/evaluation.md, \"Stages\")"
    return [text + ".", ""]


def _budget_text(budget: int | None) -> str:
    return "not recorded" if budget is None else f"{budget:,}"


def _budget_cell(report: Report, method: str, baseline: str) -> str:
    """The two columns' search budgets, marked where they differ by more than the tolerance."""
    a, b = report.search_budget(method), report.search_budget(baseline)
    text = f"{_budget_text(a)} vs {_budget_text(b)}"
    if a is None or b is None:
        return text + " (**not comparable: a budget is not recorded**)"
    return text + (" (**unequal search**)" if unequal([a, b]) else " (equal within 10%)")


def _search_lines(report: Report) -> list[str]:
    """Each column's search budget and the searches behind it (search.json)."""
    out = ["", "## Search budgets", "",
           "Env steps of every run that chose a column's settings (configurations x seeds x steps x envs; "
           "docs/evaluation.md, \"Search budgets\"). A comparison whose budgets differ by more than "
           f"{BUDGET_TOLERANCE:.0%} of the larger is marked unequal: its verdict does not stand.", "",
           "| column | search budget (env steps) | searches |", "|---|---|---|"]
    for m in report.summaries:
        entries = report.ledger.columns.get(m.label) if report.ledger else None
        what = "; ".join(f"{e.what} ({e.kind}, {e.env_steps:,}{', ' + e.where if e.where else ''})"
                         for e in entries) if entries else ("none" if entries is not None else "not recorded")
        out.append(f"| {m.label} | {_budget_text(report.search_budget(m.label))} | {what} |")
    if report.ledger and report.ledger.variants:
        out += ["", "Candidates run here (`--set`; they count towards a choice made from them):", ""]
        out += [f"- {e.what}: {e.env_steps:,} env steps" for e in report.ledger.variants]
    return out


def _peak_and_final(report: Report) -> list[str]:
    """The per-seed table of each run's best evaluation against its last: a last far below the
    best is a policy that reached a drive and lost it, which the seed-averaged curve hides."""
    with_laps = any(r.laps is not None for rs in report.runs.values() for r in rs)

    def laps(r: Run, k: int) -> str:
        return "" if r.laps is None or not math.isfinite(r.laps[k]) else f"{r.laps[k]:.2f}"

    columns = ["method", "seed", "best", "at env step", "last"] + (["laps at best", "laps at last"] if with_laps else [])
    out = ["", "## Best and last evaluation, per seed", "",
           "Each run's best evaluation (scaled performance, at env step) and its last"
           + ("; laps: the evaluation episodes' mean distance driven, in laps" if with_laps else "") + ".", "",
           "| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    for label, rs in report.runs.items():
        for r in rs:
            k = r.best
            cells = [label, str(r.seed), f"{r.scaled[k]:.3f}", f"{r.steps[k]:,.0f}", f"{r.final:.3f}"]
            out.append("| " + " | ".join(cells + ([laps(r, k), laps(r, -1)] if with_laps else [])) + " |")
    return out


def render_csv(report: Report) -> str:
    buf = io.StringIO()
    writer = csv.writer(buf)
    poi = {c["method"]: c for c in report.comparisons}
    writer.writerow(
        ["method", "seeds", "budget", "hitting_time", "max_reward", "final_reward", "reached",
         "median_hitting_time", "median_ci_low", "median_ci_high", "seed_hitting_times",
         "iqm_final", "iqm_final_low", "iqm_final_high", "iqm_auc", "iqm_auc_low", "iqm_auc_high",
         "poi_final", "poi_final_low", "poi_final_high", "poi_auc", "poi_auc_low", "poi_auc_high",
         "seed_final_scores", "seed_auc", "seed_best_scores"]
    )
    for m in report.summaries:
        st = report.statistics.get(m.label, {})
        runs = report.runs.get(m.label, [])
        estimates = [st.get("final"), st.get("auc")]
        if m.label in poi:
            estimates += [poi[m.label]["poi_final"], poi[m.label]["poi_auc"]]
        cells = []
        for e in estimates + [None] * (4 - len(estimates)):
            cells += ["", "", ""] if e is None else [f"{e.value:.6f}", f"{e.low:.6f}", f"{e.high:.6f}"]
        writer.writerow(
            [m.label, m.seeds, f"{m.budget:.0f}", "" if m.hitting_time is None else f"{m.hitting_time:.0f}",
             f"{m.max_reward:.6f}", f"{m.final_reward:.6f}", m.reached, m.median_hitting_time,
             m.median_interval[0], m.median_interval[1], ";".join(str(t) for t in m.seed_hitting_times),
             *cells, ";".join(f"{r.final:.6f}" for r in runs), ";".join(f"{r.auc:.6f}" for r in runs),
             ";".join(f"{r.scaled[r.best]:.6f}" for r in runs)]
        )
    return buf.getvalue()


def write_report(root: str | Path, title: str | None = None, threshold: float = THRESHOLD,
                 baseline: str | None = None) -> Report:
    """Build the report for ``root`` and write table.md, table.csv, curves.png and profile.png
    into it. Without ``title`` (``baseline``: the column the others are compared with), the one a
    previous report of ``root`` was given is kept."""
    from mixgail.experiments.plots import plot_curves, plot_profiles

    root = Path(root)
    if baseline is None:
        baseline = _saved(root, "baseline")
    report = build_report(root, threshold, baseline)
    if title is None:
        title = _saved(root, "title")
    heading = f"# {title}\n\n" if title else ""
    atomic_write_text(root / "table.md", heading + render_markdown(report, threshold))
    atomic_write_text(root / "table.csv", render_csv(report))
    plot_curves(  # over env steps: an offline column's curve (gradient steps) is not drawn on that axis
        {label: [(r.steps, r.scaled) for r in runs] for label, runs in report.runs.items() if runs[0].unit == ENV_STEPS},
        root / "curves.png", threshold=threshold, title=title,
    )
    plot_profiles({label: [r.final for r in runs] for label, runs in report.runs.items()}, root / "profile.png",
                  title=title)
    meta = {"title": title or "", **({"baseline": baseline} if baseline is not None else {})}
    atomic_write_text(root / REPORT_META, json.dumps(meta, indent=2) + "\n")
    return report


def _saved(root: Path, key: str) -> str | None:
    """What a previous report of ``root`` was given as ``key`` (``title``, ``baseline``)."""
    try:
        value = json.loads((root / REPORT_META).read_text()).get(key)
    except (OSError, ValueError, AttributeError):
        return None
    return value if isinstance(value, str) and value else None
