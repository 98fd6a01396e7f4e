"""`mixgail summary`: one table over several experiments, with a verdict per comparison."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mixgail.cli import main
from mixgail.experiments.summary import compare, render_summary


def _run(root: Path, env: str, label: str, algo: str, seed: int, curve: list[float]) -> None:
    d = root / label.replace(" ", "_") / f"seed_{seed}"
    d.mkdir(parents=True)
    (d / "config.json").write_text(json.dumps({"label": label, "algo": algo, "seed": seed, "env": env,
                                               "steps": 1000 * (len(curve) - 1)}))
    rows = ["env_steps,scaled_performance"] + [f"{k * 1000},{v}" for k, v in enumerate(curve)]
    (d / "progress.csv").write_text("\n".join(rows) + "\n")


def _experiment(root: Path, env: str, mix: float, paper: float, budgets: dict[str, int] | None = None) -> Path:
    """5 seeds each: GAIL ends near 0.5; MixGAIL and MixGAIL (paper) end near ``mix`` / ``paper``;
    every column's search budget 1M env steps (``budgets``: these instead, {}: none recorded)."""
    from mixgail.experiments.searches import Ledger, SearchEntry, write_ledger

    labels = ("GAIL", "MixGAIL", "MixGAIL (paper)")
    for seed in range(5):
        jitter = 0.01 * seed
        _run(root, env, "GAIL", "gail", seed, [0.0, 0.3, 0.5 + jitter])
        _run(root, env, "MixGAIL", "mixgail", seed, [0.0, mix - 0.2, mix + jitter])
        _run(root, env, "MixGAIL (paper)", "mixgail", seed, [0.0, paper - 0.2, paper + jitter])
    budgets = {label: 1_000_000 for label in labels} if budgets is None else budgets
    if budgets:
        write_ledger(root, Ledger({label: [SearchEntry("tune", "grid", 1, 1, n)] for label, n in budgets.items()}))
    return root


def test_verdicts_and_the_target_count(tmp_path: Path) -> None:
    ahead = _experiment(tmp_path / "a", "EnvA-v0", mix=0.95, paper=0.6)   # every MixGAIL seed above every GAIL seed
    behind = _experiment(tmp_path / "b", "EnvB-v0", mix=0.2, paper=0.5)   # every seed below
    comparisons = compare(ahead) + compare(behind)
    by = {(c.env, c.method, c.baseline): c for c in comparisons}
    a = by[("EnvA-v0", "MixGAIL", "GAIL")]
    assert a.poi_auc.value == 1.0 and a.poi_auc.low == 1.0 and a.verdict == "ahead" and a.reached == 5
    assert by[("EnvA-v0", "MixGAIL", "MixGAIL (paper)")].verdict == "ahead"
    b = by[("EnvB-v0", "MixGAIL", "GAIL")]
    assert b.poi_auc.value == 0.0 and b.verdict == "behind"
    text = render_summary(comparisons)
    assert "on 1 of 2 envs (EnvA-v0); significantly behind GAIL on 1 (EnvB-v0)" in text
    assert "| 1.0M vs 1.0M | ahead |" in text


def test_a_verdict_needs_equal_recorded_search_budgets(tmp_path: Path) -> None:
    # The same seeds as an "ahead": with the method's search 47.4M against GAIL's 7.4M, or with no
    # search.json at all, the comparison is no verdict, and the target counts none of it.
    unequal = _experiment(tmp_path / "u", "EnvA-v0", mix=0.95, paper=0.6,
                          budgets={"GAIL": 7_400_000, "MixGAIL": 47_400_000, "MixGAIL (paper)": 2_400_000})
    unrecorded = _experiment(tmp_path / "n", "EnvB-v0", mix=0.95, paper=0.6, budgets={})
    comparisons = compare(unequal) + compare(unrecorded)
    by = {(c.env, c.method, c.baseline): c for c in comparisons}
    assert by[("EnvA-v0", "MixGAIL", "GAIL")].poi_auc.low == 1.0
    assert by[("EnvA-v0", "MixGAIL", "GAIL")].verdict == "no verdict (unequal search)"
    assert by[("EnvB-v0", "MixGAIL", "GAIL")].verdict == "no verdict (a search budget is not recorded)"
    text = render_summary(comparisons)
    assert "| 47.4M vs 7.4M | no verdict (unequal search) |" in text
    assert "at equal recorded search budgets: probability of improvement on the AUC >= 0.75 with the CI above 0.5 " \
           "on 0 of 2 envs (none)" in text


def test_summary_command_writes_the_table_and_refuses_a_directory_as_out(tmp_path: Path, capsys) -> None:
    exp = _experiment(tmp_path / "a", "EnvA-v0", mix=0.95, paper=0.6)
    assert main(["summary", str(exp), "--out", str(tmp_path / "summary.md")]) == 0
    assert "| EnvA-v0 | MixGAIL vs GAIL | 5/5 vs 0/5 |" in (tmp_path / "summary.md").read_text()
    capsys.readouterr()
    assert main(["summary", str(exp), "--out", str(tmp_path)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is a directory" in err[0]
    assert main(["summary", str(tmp_path / "missing")]) == 1


def _draw(root: Path, env: str, draw: int, mix: float, budgets: dict[str, int] | None) -> Path:
    """A test-stage draw: 2 seeds each, GAIL ending near 0.5 and MixGAIL near ``mix``."""
    from mixgail.experiments.searches import Ledger, SearchEntry, write_ledger
    from mixgail.experiments.stage import Draw

    for seed in range(2):
        _run(root, env, "GAIL", "gail", seed, [0.0, 0.3, 0.5 + 0.01 * seed + 0.001 * draw])
        _run(root, env, "MixGAIL", "mixgail", seed, [0.0, mix - 0.2, mix + 0.01 * seed])
    (root / "stage.json").write_text(json.dumps({**Draw("test", draw).to_dict(), "protocol": {"name": "p"}}))
    if budgets is not None:
        write_ledger(root, Ledger({label: [SearchEntry("tune", "grid", 1, 1, n)] for label, n in budgets.items()}))
    return root


def test_pooled_draws_are_strata_and_a_verdict_needs_equal_budgets(tmp_path: Path, capsys) -> None:
    from mixgail.errors import MixgailError
    from mixgail.experiments.summary import compare_pooled, render_pooled

    equal = {"GAIL": 10_000_000, "MixGAIL": 10_500_000}
    dirs = [_draw(tmp_path / f"a{d}", "EnvA-v0", d, 0.95, equal) for d in range(3)]
    dirs += [_draw(tmp_path / f"b{d}", "EnvB-v0", d, 0.2, equal) for d in range(3)]
    rows = {c.envs: c for c in compare_pooled(dirs)}
    a, b, both = rows[("EnvA-v0",)], rows[("EnvB-v0",)], rows[("EnvA-v0", "EnvB-v0")]
    assert (a.strata, a.seeds, a.poi_auc.value, a.poi_auc.low, a.verdict) == (3, 2, 1.0, 1.0, "ahead")
    assert (b.poi_auc.value, b.verdict) == (0.0, "behind")
    # Over both envs every (env, draw) is a stratum: the mean of 1 and 0, and no significant difference.
    assert both.strata == 6 and both.poi_auc.value == 0.5 and both.verdict == "no significant difference"
    text = render_pooled(compare_pooled(dirs, groups={"only A": ["EnvA-v0"]}))
    assert "| EnvA-v0 | MixGAIL vs GAIL | 3 x 2 | 6/6 vs 0/6 |" in text and "10.5M vs 10.0M | ahead |" in text
    assert "| EnvA-v0, EnvB-v0 |" in text

    unequal = [_draw(tmp_path / f"u{d}", "EnvC-v0", d, 0.95, {"GAIL": 7_400_000, "MixGAIL": 47_400_000})
               for d in range(2)]
    (c,) = compare_pooled(unequal)
    assert c.poi_auc.low == 1.0 and c.verdict == "no verdict (unequal search)"
    (c,) = compare_pooled([_draw(tmp_path / f"n{d}", "EnvD-v0", d, 0.95, None) for d in range(2)])
    assert c.verdict == "no verdict (a search budget is not recorded)"

    with pytest.raises(MixgailError, match="EnvA-v0's test draw 0 is given twice"):
        compare_pooled([dirs[0], dirs[0]])
    with pytest.raises(MixgailError, match=r"--baseline Nope: not a column \(GAIL, MixGAIL\)"):
        compare_pooled(dirs, baseline="Nope")
    dev = _experiment(tmp_path / "dev", "EnvA-v0", mix=0.9, paper=0.6)  # no stage.json: dev draw 0
    with pytest.raises(MixgailError, match=r"the summary mixes stages \(dev, test\)"):
        compare_pooled([dev, dirs[1]])
    assert main(["summary", "--pool", *map(str, dirs), "--group", "broken"]) == 1
    assert "--group takes NAME=ENV,ENV" in capsys.readouterr().err
    assert main(["summary", str(dirs[0]), "--baseline", "GAIL"]) == 1
    assert "--baseline and --group apply to --pool only" in capsys.readouterr().err
    assert main(["summary", "--pool", *map(str, dirs)]) == 0


def test_a_table_where_no_method_learned_ranks_nothing(tmp_path: Path) -> None:
    from mixgail.experiments.report import build_report, render_markdown

    low = _experiment(tmp_path / "low", "EnvL-v0", mix=0.45, paper=0.3)  # GAIL ends near 0.5: it learned
    assert all(c.verdict != "no method learned within the budget" for c in compare(low))
    for seed in range(3):
        _run(tmp_path / "none", "EnvN-v0", "GAIL", "gail", seed, [0.0, 0.1, 0.2 + 0.01 * seed])
        _run(tmp_path / "none", "EnvN-v0", "MixGAIL", "mixgail", seed, [0.0, 0.3, 0.45 + 0.01 * seed])
    (c,) = compare(tmp_path / "none")
    assert c.poi_auc.low == 1.0 and c.verdict == "no method learned within the budget"
    assert "**No method learned within the budget**" in render_markdown(build_report(tmp_path / "none"))
    assert "No method learned" not in render_markdown(build_report(low))


def test_an_offline_column_gets_no_auc_comparison_with_an_online_one() -> None:
    # The published benchmark: BC, DWBC and SafeDICE's AUCs are over gradient steps, GAIL's over
    # env steps; their final scores still compare.
    from mixgail.experiments.summary import UNITS_DIFFER

    published = Path(__file__).parents[2] / "docs/results/baselines/Pendulum-v1"
    by = {c.method: c for c in compare(published) if c.baseline == "GAIL"}
    assert {m for m, c in by.items() if c.verdict == UNITS_DIFFER} == {"BC", "DWBC", "SafeDICE"}
    assert not by["2IWIL"].verdict.startswith("n/a")
    text = render_summary(list(by.values()))
    assert "| Pendulum-v1 | BC vs GAIL | 3/3 vs 3/3 | 0.836 / 0.768 | n/a | " in text
