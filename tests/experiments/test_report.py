"""A report from fabricated run directories (and from broken ones)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from mixgail.cli import main
from mixgail.experiments.report import build_report, render_csv, render_markdown, write_report


def _run(root: Path, label: str, algo: str, seed: int, curve: list[float], steps: int = 1000,
         folder: str | None = None) -> Path:
    d = root / (folder or label) / f"seed_{seed}"
    d.mkdir(parents=True)
    (d / "config.json").write_text(json.dumps({"label": label, "algo": algo, "seed": seed, "steps": steps * (len(curve) - 1)}))
    rows = ["env_steps,eval_return,scaled_performance,eta"]
    for k, v in enumerate(curve):
        rows.append(f"{k * steps},{v * 10},{v},0.5")
        rows.append(f"{k * steps + steps // 2},nan,nan,0.5")  # an iteration without evaluation
    (d / "progress.csv").write_text("\n".join(rows) + "\n")
    return d


def test_report_from_fabricated_runs(tmp_path: Path) -> None:
    _run(tmp_path, "GAIL", "gail", 0, [0.0, 0.5, 0.8, 0.9])
    _run(tmp_path, "GAIL", "gail", 1, [0.0, 0.4, 0.7, 0.96])
    _run(tmp_path, "MixGAIL", "mixgail", 0, [0.0, 0.9, 0.97, 1.0])
    _run(tmp_path, "MixGAIL", "mixgail", 1, [0.0, 0.96, 0.99, 1.0])
    report = write_report(tmp_path, title="test")
    gail, mix = report.summaries
    assert gail.label == "GAIL" and gail.hitting_time is None  # mean [0, .45, .75, .93]
    assert gail.seed_hitting_times == (float("inf"), 3000.0)
    assert mix.hitting_time == 2000 and mix.seed_hitting_times == (2000.0, 1000.0)
    (comparison,) = report.comparisons
    assert comparison["p_beats"] == 1.0 and comparison["bound"] == "<="  # GAIL's median is beyond the budget
    table = (tmp_path / "table.md").read_text()
    assert "> 3,000" in table and "2,000" in table and "MixGAIL vs GAIL" in table
    assert (tmp_path / "table.csv").read_text().startswith("method,")
    assert (tmp_path / "curves.png").stat().st_size > 10_000
    # Reproducible from the files alone: the same report twice.
    first = (tmp_path / "table.md").read_text()
    write_report(tmp_path, title="test")
    assert (tmp_path / "table.md").read_text() == first


def test_the_baseline_can_be_any_column_and_stays_chosen(tmp_path: Path, capsys) -> None:
    _run(tmp_path, "GAIL", "gail", 0, [0.0, 0.5, 0.8, 0.9])
    _run(tmp_path, "BC", "bc", 0, [0.0, 0.2, 0.3, 0.3])
    _run(tmp_path, "MixGAIL", "mixgail", 0, [0.0, 0.9, 0.97, 1.0])
    report = write_report(tmp_path, baseline="BC")
    assert {(c["method"], c["baseline"]) for c in report.comparisons} == {("GAIL", "BC"), ("MixGAIL", "BC")}
    assert "MixGAIL vs BC" in (tmp_path / "table.md").read_text()
    again = write_report(tmp_path)  # a later report keeps the chosen baseline, as it keeps the title
    assert {c["baseline"] for c in again.comparisons} == {"BC"}
    assert main(["report", str(tmp_path), "--baseline", "PPO"]) == 1
    assert "--baseline 'PPO' is not a column of" in capsys.readouterr().err


def test_nested_experiments_stay_out_of_the_report(tmp_path: Path) -> None:
    # `mixgail demo` keeps --quick and other envs in sub-folders (with their own data/), and a
    # tuning grid point has its own report.json: same labels, other settings.
    _run(tmp_path, "GAIL", "gail", 0, [0.0, 0.5, 0.8, 0.9])
    _run(tmp_path / "runs", "MixGAIL", "mixgail", 0, [0.0, 0.9, 0.97, 1.0])  # published layout: runs/<method>/seed_k
    (tmp_path / "data").mkdir()  # the experiment's own datasets do not hide it
    quick = tmp_path / "quick"
    (quick / "data").mkdir(parents=True)
    _run(quick, "GAIL", "gail", 0, [0.0, 0.1])
    point = tmp_path / "max_kl-0.02"
    point.mkdir()
    (point / "report.json").write_text("{}")
    _run(point, "MixGAIL", "mixgail", 1, [0.0, 0.2])
    report = build_report(tmp_path)
    assert {label: len(runs) for label, runs in report.runs.items()} == {"GAIL": 1, "MixGAIL": 1}


def test_variants_of_one_method_in_their_own_folders_get_their_own_columns(tmp_path: Path) -> None:
    # `mixgail experiment matrix --methods MixGAIL --set eta_decay=1.0` keeps the label "MixGAIL";
    # its runs copied beside the defaults' must not be averaged with them.
    _run(tmp_path, "GAIL", "gail", 0, [0.0, 0.5, 0.8, 0.9])
    _run(tmp_path, "MixGAIL", "mixgail", 0, [0.0, 0.9, 0.97, 1.0], folder="mixgail")
    _run(tmp_path, "MixGAIL", "mixgail", 1, [0.0, 0.8, 0.97, 1.0], folder="mixgail")
    _run(tmp_path, "MixGAIL", "mixgail", 0, [0.0, 0.1, 0.2, 0.3], folder="mixgail-const")
    report = build_report(tmp_path)
    assert {label: len(runs) for label, runs in report.runs.items()} == {
        "GAIL": 1, "MixGAIL (mixgail)": 2, "MixGAIL (mixgail-const)": 1}
    assert len(report.comparisons) == 2  # each variant against GAIL


def test_columns_put_gail_first_and_table_two_ratios_in_the_papers_order(tmp_path: Path) -> None:
    for label, algo in [("MixGAIL", "mixgail"), ("5:5", "mixgail"), ("GAIL", "gail"), ("8:2", "mixgail"),
                        ("7:3", "mixgail"), ("BC", "bc")]:
        _run(tmp_path, label, algo, 0, [0.0, 0.5], folder=label.replace(":", "-"))
    _run(tmp_path, "7:3", "mixgail", 0, [0.0, 0.5], folder="7-3-paper")  # a second setting's column
    labels = [s.label for s in build_report(tmp_path).summaries]
    assert labels == ["GAIL", "8:2", "7:3 (7-3)", "7:3 (7-3-paper)", "5:5", "BC", "MixGAIL"]
    assert list(build_report(tmp_path).runs) == labels  # the plots draw them in the same order


def test_each_seeds_best_evaluation_is_set_beside_its_last(tmp_path: Path) -> None:
    _run(tmp_path, "GAIL", "gail", 0, [0.0, 0.9, 0.2])  # reached a drive at 1,000 steps and lost it
    table = render_markdown(build_report(tmp_path))
    assert "| GAIL | 0 | 0.900 | 1,000 | 0.200 |" in table and "laps" not in table
    # A racing env's progress (eval/progress_mean, in laps) gets two columns more.
    d = _run(tmp_path, "MixGAIL", "mixgail", 0, [0.0, 0.5, 0.7])
    rows = (d / "progress.csv").read_text().splitlines()
    laps = iter(["0.1", "", "1.25", "", "1.5", ""])
    (d / "progress.csv").write_text("\n".join([rows[0] + ",eval/progress_mean"] + [f"{r},{next(laps)}" for r in rows[1:]]) + "\n")
    report = build_report(tmp_path)
    table = render_markdown(report)
    assert "| MixGAIL | 0 | 0.700 | 2,000 | 0.700 | 1.50 | 1.50 |" in table
    assert "| GAIL | 0 | 0.900 | 1,000 | 0.200 |  |  |" in table  # a run without progress leaves them empty
    assert render_csv(report).splitlines()[1].endswith(",0.900000")  # seed_best_scores


def test_a_run_cut_short_is_counted_to_its_own_end(tmp_path: Path) -> None:
    _run(tmp_path, "GAIL", "gail", 0, [0.0, 0.5, 0.8, 0.9])  # ran its 3,000 steps, never hit
    cut = _run(tmp_path, "GAIL", "gail", 1, [0.0, 0.4])  # stopped after 1,000 of 3,000
    config = json.loads((cut / "config.json").read_text())
    (cut / "config.json").write_text(json.dumps({**config, "steps": 3000}))
    report = build_report(tmp_path)
    (gail,) = report.summaries
    assert gail.seed_budgets == (3000.0, 1000.0) and gail.budget == 1000.0
    assert len(report.short_runs) == 1 and "GAIL seed 1 stopped at 1,000 of 3,000" in report.short_runs[0]
    table = render_markdown(report)
    assert "> 3,000, > 1,000" in table and "Runs cut short" in table


def test_broken_runs_are_named_and_skipped(tmp_path: Path, capsys) -> None:
    _run(tmp_path, "GAIL", "gail", 0, [0.0, 0.5, 0.96])
    bad = _run(tmp_path, "GAIL", "gail", 1, [0.0, 0.5, 0.96])
    (bad / "progress.csv").write_text("env_steps,scaled_performance\n100,zzz\n")
    missing = _run(tmp_path, "MixGAIL", "mixgail", 0, [0.0, 1.0])
    (missing / "progress.csv").unlink()
    report = build_report(tmp_path)
    assert [s.label for s in report.summaries] == ["GAIL"]
    assert len(report.warnings) == 2 and any("seed_1" in w and "corrupt" in w for w in report.warnings)
    assert main(["report", str(tmp_path)]) == 0
    assert "seed_1" in (tmp_path / "table.md").read_text()


def test_report_errors(tmp_path: Path, capsys) -> None:
    assert main(["report", str(tmp_path / "nope")]) == 1
    assert "not a directory" in capsys.readouterr().err
    assert main(["report", str(tmp_path)]) == 1
    assert "no run directories" in capsys.readouterr().err
    # A folder whose runs are all in a nested experiment (a demo's --quick): it names it.
    _run(tmp_path / "demo" / "quick", "GAIL", "gail", 0, [0.0, 0.5, 0.96])
    (tmp_path / "demo" / "quick" / "data").mkdir()
    assert main(["report", str(tmp_path / "demo")]) == 1
    err = capsys.readouterr().err.strip()
    assert f"it holds the experiment(s) {tmp_path / 'demo' / 'quick'}" in err and "mixgail report" in err
    assert len(err.splitlines()) == 1


def _with_protocol(run: Path, seeds: list[int]) -> None:
    config = json.loads((run / "config.json").read_text())
    (run / "config.json").write_text(json.dumps({**config, "eval_seeds": seeds}))


def test_report_gives_iqm_and_probability_of_improvement(tmp_path: Path) -> None:
    for seed, curve in enumerate([[0.0, 0.2, 0.4], [0.0, 0.3, 0.5], [0.0, 0.1, 0.6], [0.0, 0.2, 0.7]]):
        _with_protocol(_run(tmp_path, "GAIL", "gail", seed, curve), [5, 6])
    for seed, curve in enumerate([[0.0, 0.8, 0.9], [0.0, 0.9, 1.0], [0.0, 0.7, 0.8], [0.0, 1.0, 1.1]]):
        _with_protocol(_run(tmp_path, "MixGAIL", "mixgail", seed, curve), [5, 6])
    report = write_report(tmp_path, title="a title")
    # IQM of 4 finals = mean of the middle two: GAIL (0.5 + 0.6) / 2, MixGAIL (0.9 + 1.0) / 2.
    assert report.statistics["GAIL"]["final"].value == pytest.approx(0.55)
    assert report.statistics["MixGAIL"]["final"].value == pytest.approx(0.95)
    # AUC of [0, a, b] at steps [0, 1000, 2000]: trapezoids (0 + a) / 2 + (a + b) / 2 per 1000
    # steps, over a 2000-step span: (2a + b) / 4.
    gail_auc = sorted((2 * a + b) / 4 for a, b in [(0.2, 0.4), (0.3, 0.5), (0.1, 0.6), (0.2, 0.7)])
    assert report.statistics["GAIL"]["auc"].value == pytest.approx(np.mean(gail_auc[1:3]))
    (c,) = report.comparisons
    assert c["poi_final"].value == 1.0 and c["poi_auc"].value == 1.0  # every MixGAIL seed above every GAIL seed
    table = (tmp_path / "table.md").read_text()
    assert "## IQM" in table and "## Probability of improvement" in table and "| MixGAIL vs GAIL | 1.00 [1.00, 1.00]" in table
    assert "same 2 episodes (reset seeds 5..6)" in table
    assert (tmp_path / "profile.png").stat().st_size > 10_000
    # A later `mixgail report DIR` without --title keeps the experiment's title.
    write_report(tmp_path)
    assert (tmp_path / "table.md").read_text().startswith("# a title\n")


def test_runs_evaluated_on_other_episodes_are_refused(tmp_path: Path, capsys) -> None:
    _with_protocol(_run(tmp_path, "GAIL", "gail", 0, [0.0, 0.5]), [5, 6])
    other = _run(tmp_path, "MixGAIL", "mixgail", 0, [0.0, 0.9])
    _with_protocol(other, [7, 8])
    assert main(["report", str(tmp_path)]) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: runs were evaluated on different episodes") and "\n" not in err
    assert "GAIL/seed_0" in err and "MixGAIL/seed_0" in err
    assert not (tmp_path / "table.md").exists()
