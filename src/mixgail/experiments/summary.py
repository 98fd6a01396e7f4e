"""`mixgail summary DIR...`: one table over several experiments (the evidence matrix).

Each DIR is an experiment directory (``mixgail experiment ... --out DIR``) on its own env. For
every method other than the GAIL baseline, per experiment: the seeds reaching 0.95, its IQM
AUC, and the probability of improvement over GAIL on the AUC and on the final score with their
95% stratified-bootstrap CIs; and, where the experiment has both, MixGAIL (the defaults) against
MixGAIL (the paper's settings). A verdict per comparison: "ahead" when the CI's lower bound is
above 0.5, "behind" when its upper bound is below 0.5, else "no significant difference".
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from mixgail.errors import MixgailError
from mixgail.experiments.report import build_report
from mixgail.experiments.statistics import Estimate, probability_of_improvement_estimate

TARGET_POI = 0.75
"""The evidence matrix's target: MixGAIL's probability of improvement over GAIL (on the AUC)."""


@dataclass(frozen=True)
class Comparison:
    """One method against one baseline in one experiment."""

    env: str
    method: str
    baseline: str
    seeds: int
    reached: int
    baseline_reached: int
    auc: Estimate
    baseline_auc: Estimate
    poi_auc: Estimate
    poi_final: Estimate

    @property
    def verdict(self) -> str:
        if self.poi_auc.low > 0.5:
            return "ahead"
        if self.poi_auc.high < 0.5:
            return "behind"
        return "no significant difference"


def compare(directory: str | Path) -> list[Comparison]:
    """Every method of the experiment in ``directory`` against its GAIL baseline, and MixGAIL
    against MixGAIL (paper) where both are there."""
    directory = Path(directory)
    report = build_report(directory)
    baselines = [label for label, runs in report.runs.items() if runs[0].algo == "gail"]
    if not baselines:
        raise MixgailError(f"{directory}: no GAIL runs to compare with")
    env = next(iter(report.runs.values()))[0].env or directory.name
    by_label = {s.label: s for s in report.summaries}
    pairs = [(label, baselines[0]) for label in report.runs if label not in baselines]
    if "MixGAIL" in report.runs and "MixGAIL (paper)" in report.runs:
        pairs.append(("MixGAIL", "MixGAIL (paper)"))
    out = []
    for method, base in pairs:
        runs, base_runs = report.runs[method], report.runs[base]
        out.append(Comparison(
            env=env, method=method, baseline=base, seeds=len(runs),
            reached=by_label[method].reached, baseline_reached=by_label[base].reached,
            auc=report.statistics[method]["auc"], baseline_auc=report.statistics[base]["auc"],
            poi_auc=probability_of_improvement_estimate([r.auc for r in runs], [r.auc for r in base_runs]),
            poi_final=probability_of_improvement_estimate([r.final for r in runs], [r.final for r in base_runs]),
        ))
    return out


def render_summary(comparisons: list[Comparison], method: str = "MixGAIL") -> str:
    """The table, and the target's count for ``method`` against GAIL."""
    lines = [
        "| env | method vs baseline | seeds at 0.95 | IQM AUC (method / baseline) | P(improvement), AUC | "
        "P(improvement), final | verdict (AUC) |",
        "|---|---|---|---|---|---|---|",
    ]
    for c in comparisons:
        lines.append(
            f"| {c.env} | {c.method} vs {c.baseline} | {c.reached}/{c.seeds} vs {c.baseline_reached}/{c.seeds} | "
            f"{c.auc.value:.3f} / {c.baseline_auc.value:.3f} | {c.poi_auc.text(2)} | {c.poi_final.text(2)} | "
            f"{c.verdict} |"
        )
    against_gail = [c for c in comparisons if c.method == method and not c.baseline.startswith("MixGAIL")]
    met = [c.env for c in against_gail if c.poi_auc.value >= TARGET_POI and c.poi_auc.low > 0.5]
    behind = [c.env for c in against_gail if c.verdict == "behind"]
    lines += [
        "",
        f"{method} vs GAIL: probability of improvement on the AUC >= {TARGET_POI} with the CI above 0.5 on "
        f"{len(met)} of {len(against_gail)} envs ({', '.join(met) or 'none'}); significantly behind GAIL on "
        f"{len(behind)} ({', '.join(behind) or 'none'}).",
    ]
    return "\n".join(lines) + "\n"
