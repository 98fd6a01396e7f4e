"""The baselines preset (issue 30 item 5): its columns and data, a tiny end-to-end run that
resumes, the report's --baseline, and the one-line refusals of bad input."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from mixgail.cli import main
from mixgail.data.demonstrations import load_demonstrations
from mixgail.errors import MixgailError
from mixgail.experiments.presets import check_offline_settings, make_preset, method_roles
from mixgail.experiments.report import GRADIENT_STEPS, build_report, read_run, render_markdown, write_report
from mixgail.experiments.runner import run_experiment

ENV = "mixgail/RCCar-v0"
# The demo's under-trained PPO checkpoint crashes on the RC car: the negatives without a PPO run.
CRASHING = Path(__file__).parents[2] / "src/mixgail/experiments/demo_sources/mixgail-RCCar-v0/policy_4096.pt"
# Tiny online runs; every pool episode labelled (five episodes: a 20% draw may hold no expert one).
TINY = {"num_envs": 4, "rollout_steps": 32, "eval_every": 128, "eval_episodes": 2, "critic_epochs": 1,
        "confidence_steps": 50, "labelled_fraction": 1.0}
LABELS = ["GAIL", "MixGAIL", "2IWIL", "IC-GAIL", "BC", "DWBC", "SafeDICE"]


def _tiny_preset():
    preset = make_preset("baselines", ENV, steps=256, pairs=64)
    return dataclasses.replace(preset, grad_steps=64, negative_source=str(CRASHING))


def test_the_columns_are_every_method_at_its_defaults_on_table_one_s_data() -> None:
    preset = make_preset("baselines", "mixgail/Racing-v0")
    assert [m.label for m in preset.methods] == LABELS
    assert [m.algo for m in preset.methods] == ["gail", "mixgail", "2iwil", "ic-gail", "bc", "dwbc", "safedice"]
    assert all(not m.overrides and m.tuned_from is None and not m.search for m in preset.methods)
    sizes = {m.label: (m.expert_pairs, m.negative_pairs) for m in preset.methods}
    table1 = {m.label: (m.expert_pairs, m.negative_pairs) for m in make_preset("table1", "mixgail/Racing-v0").methods}
    assert sizes["GAIL"] == sizes["BC"][:1] + (0,) == table1["GAIL"]  # GAIL's and BC's expert set: Table I's
    assert {sizes[k] for k in ("MixGAIL", "2IWIL", "IC-GAIL", "DWBC", "SafeDICE")} == {table1["MG (decay)"]}
    assert [method_roles(m.algo) for m in preset.methods][2:] == [
        ("unlabelled",), ("unlabelled",), ("expert",), ("expert", "unlabelled"), ("unlabelled", "negative")]


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """The benchmark at tiny sizes on the RC car, run once, then the same call again: 7 runs in 2
    workers, each a spawned interpreter (92 s for both calls on the shared 2-core machine at load
    average 8-9, beside a sweep and other helpers' tests; not measured idle)."""
    out = tmp_path_factory.mktemp("baselines") / "exp"
    _, first = run_experiment(_tiny_preset(), 1, out, overrides=TINY, workers=2, show_progress=False,
                              log=lambda _: None)
    table = (out / "table.md").read_bytes()
    _, again = run_experiment(_tiny_preset(), 1, out, overrides=TINY, workers=2, show_progress=False,
                              log=lambda _: None)
    return out, first, again, table


def test_a_tiny_benchmark_runs_every_column_and_resumes(tiny_run) -> None:
    out, first, again, table = tiny_run
    assert [r.status for r in first] == ["done"] * 7, [r.message for r in first]
    assert [r.status for r in again] == ["skipped"] * 7  # the same command: finished runs skipped
    assert (out / "table.md").read_bytes() == table
    report = build_report(out)
    assert sorted(report.runs) == sorted(LABELS)
    assert [m.label for m in report.summaries] == ["GAIL", "2IWIL", "IC-GAIL", "MixGAIL", "BC", "DWBC", "SafeDICE"]
    assert {c["baseline"] for c in report.comparisons} == {"GAIL"}  # the registry's default baseline


def test_the_pool_holds_exactly_mixgail_s_episodes_and_each_method_gets_its_roles(tiny_run) -> None:
    out = tiny_run[0]
    pool = load_demonstrations(out / "data" / "pool_32_32")
    expert, negative = load_demonstrations(out / "data" / "expert_32"), load_demonstrations(out / "data" / "negative_32")
    assert pool.label == "unlabelled" and pool.num_pairs == expert.num_pairs + negative.num_pairs
    assert sorted(e.label for e in pool.episodes) == sorted([e.label for e in expert.episodes + negative.episodes])
    config = lambda slug: json.loads((out / slug / "seed_0" / "config.json").read_text())  # noqa: E731
    data = str(out / "data")
    assert config("2iwil")["unlabelled"] == f"{data}/pool_32_32" and "expert" not in config("2iwil")
    assert (config("dwbc")["expert"], config("dwbc")["unlabelled"]) == (f"{data}/expert_32", f"{data}/pool_32_32")
    assert (config("safedice")["unlabelled"], config("safedice")["negative"]) == (f"{data}/pool_32_32",
                                                                                   f"{data}/negative_32")
    assert config("bc")["expert"] == config("gail")["expert"] == f"{data}/expert_64"
    assert config("bc")["steps"] == 64 and config("gail")["steps"] == 256


def test_the_offline_columns_are_read_over_gradient_steps_and_state_zero_env_steps(tiny_run) -> None:
    out = tiny_run[0]
    run = read_run(out / "dwbc" / "seed_0")
    assert run.label == "DWBC" and run.unit == GRADIENT_STEPS and list(run.steps) == [0.0, 64.0]
    text = render_markdown(build_report(out))
    assert "| Training budget | 256 env steps | " in text and "64 gradient steps, 0 env steps |" in text
    assert "- BC vs GAIL: hitting-time ratio (median / median) n/a (BC counts gradient steps, GAIL env steps)\n" in text
    assert "| BC vs GAIL | 0.00 [no CI: one seed] | n/a (gradient steps vs env steps) |" in text  # no AUC across units
    ledger = json.loads((out / "search.json").read_text())["columns"]
    assert all(ledger[label]["env_steps"] == 0 for label in ("2IWIL", "IC-GAIL", "BC", "DWBC", "SafeDICE"))
    assert "| BC | 0 | none |" in text  # each column's search budget, in the table
    variants = [e["what"] for e in json.loads((out / "search.json").read_text())["variants"]]
    assert "BC with eval_episodes=2, eval_every=128" in variants  # an offline column: only what it reads


def test_a_published_benchmark_reports_the_same(tiny_run, tmp_path) -> None:
    from mixgail.experiments.publish import publish

    out = tiny_run[0]
    dest = tmp_path / "published"
    publish(out, dest)
    assert "grad_steps" not in (dest / "runs" / "dwbc" / "seed_0" / "progress.csv").read_text()
    write_report(dest)
    assert (dest / "table.md").read_text() == (out / "table.md").read_text()


def test_the_baseline_is_the_column_named(tiny_run, tmp_path) -> None:
    out = tiny_run[0]
    report = build_report(out, baseline="BC")
    assert {c["baseline"] for c in report.comparisons} == {"BC"} and len(report.comparisons) == 6
    with pytest.raises(MixgailError, match=r"--baseline 'Nope' is not a column of .*; its columns: GAIL, 2IWIL"):
        build_report(out, baseline="Nope")


def _refused(args: list[str], tmp_path, capsys) -> str:
    out = tmp_path / "exp"
    assert main(["experiment", "baselines", "--env", ENV, "--out", str(out), *args]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and not out.exists(), err
    return err[0]


@pytest.mark.parametrize("args, message", [
    (["--baseline", "Nope"], "--baseline 'Nope' is not a column of baselines; its columns: GAIL, MixGAIL, 2IWIL, "
                             "IC-GAIL, BC, DWBC, SafeDICE"),
    (["--methods", "GAIL,BC", "--baseline", "MixGAIL"], "--baseline 'MixGAIL' is not a column of baselines; its "
                                                       "columns: GAIL, BC"),
    (["--set", "num_envs=4"], "--set num_envs: BC, DWBC, SafeDICE (offline, 0 env steps to learn) do not read it"),
    (["--set", "eval_every=100"], "--set eval_every: counted in env steps by the online columns and in gradient "
                                  "steps by BC, DWBC, SafeDICE"),
    (["--set", "lr=0.001"], "--set lr: the preset's methods differ in it"),
    (["--grad-steps", "-5"], "--grad-steps must be > 0, got -5"),
    (["--paper"], "--paper does not apply to the baselines"),
    (["--tuned", "tuning.json"], "--tuned does not apply to the baselines"),
])
def test_bad_input_is_refused_in_one_line_before_anything_is_written(args, message, tmp_path, capsys) -> None:
    assert message in _refused(args, tmp_path, capsys)


def test_an_env_step_setting_is_taken_where_no_offline_column_runs(tmp_path) -> None:
    preset = make_preset("baselines", ENV)
    online = dataclasses.replace(preset, methods=preset.methods[:4])
    check_offline_settings(online, ["num_envs"])  # no offline column: nothing to refuse
    with pytest.raises(MixgailError, match="--set num_envs: BC, DWBC, SafeDICE .* do not read it"):
        check_offline_settings(preset, ["num_envs"])


def test_grad_steps_needs_an_offline_column_and_the_dev_stage(tmp_path, capsys) -> None:
    out = tmp_path / "exp"
    assert main(["experiment", "table1", "--env", ENV, "--grad-steps", "10", "--out", str(out)]) == 1
    assert "--grad-steps is the offline columns' budget" in capsys.readouterr().err
    assert main(["tune", "baselines", "--grid", "max_kl=0.01,0.02", "--out", str(out)]) == 1
    assert "the baselines preset is not tuned" in capsys.readouterr().err
    assert not out.exists()
