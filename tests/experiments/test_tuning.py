"""`mixgail tune`: the same grid for every method, each method's own best point, and the
evidence-matrix preset it is meant for."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mixgail.cli import main
from mixgail.errors import MixgailError
from mixgail.experiments import presets
from mixgail.experiments.presets import make_preset
from mixgail.experiments.report import build_report
from mixgail.experiments.settings import parse_grid
from mixgail.experiments.tuning import check_grid, grid_points, load_tuned, point_name, run_tuning
from mixgail.trainers.config import PAPER_SETTINGS

ENV = "mixgail/RCCar-v0"
TINY = {"num_envs": 4, "rollout_steps": 32, "eval_every": 128, "eval_episodes": 2, "critic_epochs": 1}


def test_matrix_preset_has_the_defaults_and_the_papers_settings() -> None:
    preset = make_preset("matrix", "mixgail/Racing-v0")
    by_label = {m.label: m for m in preset.methods}
    assert list(by_label) == ["GAIL", "MixGAIL", "MixGAIL (paper)"]  # GAIL's defaults are the paper's
    assert by_label["MixGAIL (paper)"].overrides == {"eta_schedule": "conditional", **PAPER_SETTINGS}
    assert by_label["MixGAIL"].overrides == {}  # the library's defaults, the eta schedule included
    table1 = {m.label: m for m in make_preset("table1", "mixgail/Racing-v0").methods}
    assert by_label["GAIL"].expert_pairs == table1["GAIL"].expert_pairs  # Table I's data sizes
    assert (by_label["MixGAIL"].expert_pairs, by_label["MixGAIL"].negative_pairs) == (
        table1["MG (decay)"].expert_pairs, table1["MG (decay)"].negative_pairs)


def test_gail_gets_a_paper_column_once_its_defaults_differ(monkeypatch) -> None:
    # As if the paper's GAIL reward were another form than GAIL's default (-logD); cor_offset
    # differs too, but GAIL does not read it.
    monkeypatch.setattr(presets, "PAPER_SETTINGS", {**PAPER_SETTINGS, "reward_form": "logit", "cor_offset": 0.5})
    methods = make_preset("matrix", "mixgail/Racing-v0").methods
    assert [m.label for m in methods] == ["GAIL", "GAIL (paper)", "MixGAIL", "MixGAIL (paper)"]
    assert methods[1].algo == "gail" and methods[1].overrides == {"reward_form": "logit"}


def test_grid_is_the_full_product_in_order() -> None:
    assert grid_points({"a": [1, 2], "b": ["x", "y"]}) == [
        {"a": 1, "b": "x"}, {"a": 1, "b": "y"}, {"a": 2, "b": "x"}, {"a": 2, "b": "y"}]
    assert point_name({"max_kl": 0.02, "policy_hidden": (32, 32)}) == "max_kl-0.02_policy_hidden-32-32"
    with pytest.raises(MixgailError, match="listed twice"):
        grid_points({"a": [1, 1]})


def test_parse_grid_types_every_value() -> None:
    preset = make_preset("matrix", ENV)
    grid = parse_grid(["max_kl=0.005,0.01", "policy_hidden=[32,32],[64,64]", "cor_method=exact,knn"], preset)
    assert grid == {"max_kl": [0.005, 0.01], "policy_hidden": [(32, 32), (64, 64)], "cor_method": ["exact", "knn"]}
    assert parse_grid(["disc_epochs=1,2"], preset) == {"disc_epochs": [1, 2]}


@pytest.mark.parametrize(
    "items, message",
    [
        (["max_kl"], "--grid takes KEY=V1,V2,..., got 'max_kl'"),
        (["maxkl=0.1,0.2"], "--grid maxkl: unknown setting"),
        (["max_kl=0.01,abc"], "--grid max_kl: expected float, got 'abc'"),
        (["disc_epochs=1,2.5"], "--grid disc_epochs: expected int, got 2.5"),
        (["max_kl=0.01,-1"], "max-kl must be > 0"),
        (["seed=1,2"], "--grid seed: set by --seeds"),
        (["cor_offset=0,0.5"], "--grid cor_offset: the preset's methods differ in it"),
        (["max_kl=0.01", "max_kl=0.02"], "--grid max_kl: given twice"),
    ],
)
def test_bad_grids_are_one_line_errors(items, message) -> None:
    with pytest.raises(MixgailError, match=message.replace("(", r"\(").replace(")", r"\)").replace(".", r"\.")):
        parse_grid(items, make_preset("matrix", ENV))


def test_the_grid_refuses_what_set_refuses_and_no_more() -> None:
    # Table II's ratios all decay eta (GAIL does not read it): one value for every run, so it may
    # be searched, as it may be --set; the matrix's CoR offsets tell its methods apart.
    check_grid(make_preset("table2", ENV), {"eta_schedule": ["constant", "exponential"]}, {})
    with pytest.raises(MixgailError, match="--grid cor_offset: the preset's methods differ in it"):
        check_grid(make_preset("matrix", ENV), {"cor_offset": [0.0, 0.5]}, {})
    with pytest.raises(MixgailError, match="--grid eta_schedule: also given by --set"):
        check_grid(make_preset("table2", ENV), {"eta_schedule": ["constant"]}, {"eta_schedule": "constant"})


@pytest.fixture(scope="module")
def tuned(tmp_path_factory) -> tuple[Path, dict]:
    """A 2-point search of the matrix preset on RCCar-v0 at tiny sizes (1 seed, 256 steps)."""
    mp = pytest.MonkeyPatch()
    mp.setitem(presets.NEGATIVE_TRAIN_STEPS, ENV, 2048)
    try:
        out = tmp_path_factory.mktemp("tune")
        preset = make_preset("matrix", ENV, steps=256, pairs=64)
        summary, results = run_tuning(preset, {"max_kl": [0.01, 0.05]}, 1, out, overrides=TINY, workers=2,
                                      show_progress=False, log=lambda line: None)
        assert [r.status for r in results] == ["done"] * 6
        return out, summary
    finally:
        mp.undo()


def test_every_method_has_the_same_budget_and_its_own_best_point(tuned) -> None:
    out, summary = tuned
    assert summary["budget_env_steps_per_method"] == 2 * 1 * 256
    for method in ("gail", "mixgail", "mixgail-paper"):
        configs = [json.loads(p.read_text()) for p in sorted(out.glob(f"*/{method}/seed_*/config.json"))]
        assert sorted(c["max_kl"] for c in configs) == [0.01, 0.05] and {c["steps"] for c in configs} == {256}
    for label in summary["methods"]:
        aucs = [build_report(out / point_name(p)).statistics[label]["auc"].value
                for p in ({"max_kl": 0.01}, {"max_kl": 0.05})]
        best = {"max_kl": 0.01} if aucs[0] >= aucs[1] else {"max_kl": 0.05}
        assert summary["best"][label] == best, (label, aucs)
    assert json.loads((out / "tuning.json").read_text()) == json.loads(json.dumps(summary))
    text = (out / "tuning.md").read_text()
    assert "every method had the same budget: 512 env steps" in text and text.count("**(chosen)**") == 3
    assert (out / "max_kl-0.01" / "table.md").exists() and (out / "max_kl-0.05" / "curves.png").exists()


def test_rerun_skips_and_a_changed_setting_is_refused(tuned) -> None:
    out, _ = tuned
    preset = make_preset("matrix", ENV, steps=256, pairs=64)
    lines: list[str] = []
    _, results = run_tuning(preset, {"max_kl": [0.01, 0.05]}, 1, out, overrides=TINY, workers=2,
                            show_progress=False, log=lines.append)
    assert [r.status for r in results] == ["skipped"] * 6
    with pytest.raises(MixgailError, match=r"was made with other settings: critic_epochs \(1 -> 2\)"):
        run_tuning(preset, {"max_kl": [0.01, 0.05]}, 1, out, overrides={**TINY, "critic_epochs": 2}, workers=2,
                   show_progress=False, log=lambda line: None)


def test_tuned_settings_reach_each_method(tuned) -> None:
    out, summary = tuned
    preset = load_tuned(out / "tuning.json", make_preset("matrix", "mixgail/Racing-v0"))
    for method in preset.methods:
        assert method.overrides["max_kl"] == summary["best"][method.label]["max_kl"]
    with pytest.raises(MixgailError, match="tuned the preset 'matrix', not 'table1'"):
        load_tuned(out / "tuning.json", make_preset("table1", ENV))
    with pytest.raises(MixgailError, match="no such file"):
        load_tuned(out / "missing.json", preset)


def test_bad_tune_and_tuned_input_on_the_command_line(tuned, tmp_path, capsys) -> None:
    out, _ = tuned
    cases = [
        (["tune", "matrix", "--out", str(tmp_path / "t")], "give at least one --grid"),
        (["tune", "matrix", "--grid", "cor_offset=0,0.5", "--out", str(tmp_path / "t")],
         "--grid cor_offset: the preset's methods differ in it"),
        (["tune", "matrix", "--grid", "max_kl=0.01,0.02", "--set", "max_kl=0.01", "--out", str(tmp_path / "t")],
         "--grid max_kl: also given by --set"),
        (["experiment", "matrix", "--paper", "--out", str(tmp_path / "t")], "--paper does not apply to the matrix"),
        (["experiment", "table1", "--tuned", str(out / "tuning.json"), "--out", str(tmp_path / "t")],
         "tuned the preset 'matrix', not 'table1'"),
        (["experiment", "matrix", "--tuned", str(out / "tuning.json"), "--set", "max_kl=0.02",
          "--out", str(tmp_path / "t")], "--set max_kl: the preset's methods differ in it"),
    ]
    for args, message in cases:
        assert main(args) == 1, args
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("error: ") and message in err[0], (args, err)
        assert not (tmp_path / "t").exists()


def test_unequal_spaces_are_refused_before_anything_runs(tmp_path) -> None:
    from mixgail.experiments.settings import parse_method_grids
    from mixgail.experiments.tuning import method_spaces

    preset = make_preset("matrix", ENV)
    own = parse_method_grids(["MixGAIL:eta_schedule=constant,conditional", "GAIL:reward_form=-logD,logit"], preset)
    assert own == {"MixGAIL": {"eta_schedule": ["constant", "conditional"]}, "GAIL": {"reward_form": ["-logD", "logit"]}}
    with pytest.raises(MixgailError, match=r"unequal budgets \(GAIL 2, MixGAIL 2, MixGAIL \(paper\) 1 configurations"):
        method_spaces(preset, {}, own)
    spaces = method_spaces(preset, {"max_kl": [0.01, 0.02]}, {**own, "MixGAIL (paper)": {"disc_lr": [1e-4, 3e-4]}})
    assert [len(points) for points in spaces.values()] == [4, 4, 4]
    assert spaces["GAIL"][1] == {"max_kl": 0.01, "reward_form": "logit"}
    for items, message in [
        (["GAIL:cor_offset=0,0.5"], "gail does not read cor_offset"),
        (["MixGAIL (paper):cor_offset=0,0.5"], "it is what makes the column MixGAIL (paper)"),
        (["Nobody:max_kl=0.1,0.2"], "not a method of matrix"),
        (["max_kl=0.1,0.2"], "--grid-for takes LABEL:KEY=V1,V2"),
    ]:
        with pytest.raises(MixgailError, match=message.replace("(", r"\(").replace(")", r"\)")):
            parse_method_grids(items, preset)
    assert main(["tune", "matrix", "--grid-for", "GAIL:max_kl=0.01,0.02", "--out", str(tmp_path / "t")]) == 1
    assert not (tmp_path / "t").exists()


@pytest.mark.slow  # two envs' data phases and 8 runs: about 1-2 min on 2 cores
def test_own_spaces_on_two_dev_envs_choose_by_the_mean_and_count_every_env(tmp_path, monkeypatch) -> None:
    from mixgail.experiments.presets import select_methods
    from mixgail.experiments.settings import parse_method_grids

    monkeypatch.setitem(presets.NEGATIVE_TRAIN_STEPS, ENV, 2048)
    monkeypatch.setitem(presets.NEGATIVE_TRAIN_STEPS, "mixgail/Racing-v0", 2048)
    # So short a PPO run does not crash on Racing-v0 yet: every low-return episode is a negative here.
    monkeypatch.setitem(presets.NEGATIVE_CRITERION, "mixgail/Racing-v0", {"max_return": 1e12})
    per_env = [select_methods(make_preset("matrix", env, steps=256, pairs=64), ["GAIL", "MixGAIL"])
               for env in (ENV, "mixgail/Racing-v0")]
    own = parse_method_grids(["GAIL:max_kl=0.01,0.05", "MixGAIL:eta_schedule=constant,conditional"], per_env[0])
    summary, results = run_tuning(per_env, {}, 1, tmp_path, overrides=TINY, workers=2, show_progress=False,
                                  log=lambda line: None, method_grids=own)
    assert [r.status for r in results] == ["done"] * 8
    assert summary["budget_env_steps"] == {"GAIL": 2 * 1 * 256 * 2, "MixGAIL": 2 * 1 * 256 * 2}
    assert summary["search"]["MixGAIL"]["keys"] == ["eta_schedule"] and len(summary["search"]["GAIL"]["envs"]) == 2
    for label, key in (("GAIL", "max_kl"), ("MixGAIL", "eta_schedule")):
        means = []
        for row in summary["points"]:
            if label in row["scores"]:
                per = [build_report(tmp_path / d / row["dir"]).statistics[label]["auc"].value
                       for d in ("RCCar-v0", "Racing-v0")]
                assert row["scores"][label]["auc"] == pytest.approx(sum(per) / 2)
                means.append((row["scores"][label]["auc"], row["point"]))
        assert summary["best"][label] == max(means, key=lambda t: t[0])[1] and key in summary["best"][label]
    assert "mean over the 2 envs" in (tmp_path / "tuning.md").read_text()
    # The verdict's tuned columns take these choices and carry the search that made them.
    verdict = load_tuned(tmp_path / "tuning.json", make_preset("verdict", "Hopper-v5"))
    by_label = {m.label: m for m in verdict.methods}
    assert by_label["GAIL (tuned)"].overrides == summary["best"]["GAIL"] and by_label["GAIL"].overrides == {}
    assert by_label["MixGAIL (tuned)"].search[0].env_steps == 1024 and not by_label["MixGAIL"].search


def test_points_listed_one_by_one_screen_options_at_equal_budgets() -> None:
    from mixgail.experiments.tuning import check_grid, method_spaces

    preset = make_preset("matrix", ENV)
    screen = [{}, {"disc_spectral_norm": True}, {"disc_grad_penalty": 1.0, "disc_grad_penalty_target": "r1"}]
    spaces = method_spaces(preset, {}, None, screen)
    assert all(points == screen for points in spaces.values())  # every method the same three points
    assert [point_name(p) for p in screen][:2] == ["defaults", "disc_spectral_norm-True"]
    # With a method's own keys, each listed point is crossed with them (still equal counts).
    own = {"MixGAIL": {"eta_schedule": ["constant", "conditional"]}, "GAIL": {"reward_form": ["-logD", "logit"]},
           "MixGAIL (paper)": {"disc_lr": [1e-4, 3e-4]}}
    crossed = method_spaces(preset, {}, own, screen)
    assert crossed["GAIL"][:2] == [{"reward_form": "-logD"}, {"reward_form": "logit"}]
    assert [len(p) for p in crossed.values()] == [6, 6, 6]
    for args, message in [
        (({}, None, [{}, {}]), "--point defaults is listed twice"),
        (({}, None, []), "no --point given"),
        (({}, {"GAIL": {"disc_spectral_norm": [False, True]}}, screen), "also in the shared space"),
    ]:
        with pytest.raises(MixgailError, match=message):
            method_spaces(preset, *args)
    with pytest.raises(MixgailError, match="not both"):
        check_grid(preset, {"max_kl": [0.01, 0.02]}, {}, screen)
    with pytest.raises(MixgailError, match="--grid cor_offset: the preset's methods differ in it"):
        check_grid(preset, {}, {}, [{"cor_offset": 0.0}])
    with pytest.raises(MixgailError, match="--grid disc_spectral_norm: also given by --set"):
        check_grid(preset, {}, {"disc_spectral_norm": True}, screen)


def test_the_last_three_evaluations_can_choose_instead_of_the_auc(tuned) -> None:
    import numpy as np

    from mixgail.experiments.metrics import stability
    from mixgail.experiments.statistics import iqm

    out, _ = tuned
    preset = make_preset("matrix", ENV, steps=256, pairs=64)
    listed = [{"max_kl": 0.01}, {"max_kl": 0.05}]
    summary, results = run_tuning(preset, {}, 1, out, overrides=TINY, workers=2, show_progress=False,
                                  log=lambda line: None, points=listed, criterion="last3")
    assert [r.status for r in results] == ["skipped"] * 6  # the same runs as the grid's, listed one by one
    assert summary["criterion"] == "IQM mean of the last three evaluations" and summary["criterion_key"] == "last3"
    for label in summary["methods"]:
        last3 = []
        for p in listed:
            runs = build_report(out / point_name(p)).runs[label]
            kept = [stability(run.scaled) for run in runs]
            last3.append(iqm(np.array([k.last_mean for k in kept])))
            row = summary["points"][listed.index(p)]["scores"][label]
            assert row["last3"] == pytest.approx(last3[-1]) and row["holds"] == sum(k.holds for k in kept)
        assert summary["best"][label] == listed[0 if last3[0] >= last3[1] else 1], (label, last3)
    text = (out / "tuning.md").read_text()
    assert "Criterion: the IQM mean of the last three evaluations" in text and " hold" in text
    with pytest.raises(MixgailError, match="--criterion 'best': not a criterion; known: auc, last3"):
        run_tuning(preset, {}, 1, out, overrides=TINY, points=listed, criterion="best", log=lambda line: None)


def test_points_and_criterion_on_the_command_line(tmp_path, capsys) -> None:
    from mixgail.experiments.settings import parse_points

    preset = make_preset("matrix", ENV)
    assert parse_points(["defaults", "policy_hidden=[32,32],max_kl=0.02", "disc_spectral_norm=true"], preset) == [
        {}, {"policy_hidden": (32, 32), "max_kl": 0.02}, {"disc_spectral_norm": True}]
    out = str(tmp_path / "t")
    for args, message in [
        (["--point", "defaults", "--criterion", "best"], "--criterion 'best': not a criterion; known: auc, last3"),
        (["--point", "disc_spectral_norm"], "--point takes KEY=V,KEY=V,... or defaults"),
        (["--point", "max_kl=0.01,max_kl=0.02"], "max_kl given twice"),
        (["--point", "nothing=1"], "--point nothing: unknown setting"),
        (["--point", "defaults", "--point", "defaults"], "--point defaults is listed twice"),
        (["--point", "defaults", "--grid", "max_kl=0.01,0.02"], "not both"),
        (["--point", "max_kl=-1"], "must be > 0, got -1.0"),
    ]:
        assert main(["tune", "matrix", *args, "--out", out]) == 1, args
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("error: ") and message in err[0], (args, err)
        assert not (tmp_path / "t").exists()
