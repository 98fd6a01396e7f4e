"""The demo: its stated times (the committed measurement in docs/results/demo/README.md, the
README, `mixgail demo --help` and the closing line agree), where
each env and size writes, and its one-line errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mixgail.cli import main
from mixgail.envs.profiles import env_profile
from mixgail.errors import MixgailError
from mixgail.experiments.demo import DEFAULT_ENV, DEMOS, MEASURED_LOAD, MEASURED_S, demo_for, demo_out
from mixgail.experiments.report import find_runs

ROOT = Path(__file__).resolve().parents[2]


def _flat(path: Path) -> str:
    return " ".join(path.read_text().split())


def test_the_stated_demo_times_are_the_committed_measurement(capsys) -> None:
    # The times were measured once, from a fresh clone, and docs/results/demo/README.md records
    # that measurement beside the runs it made. MEASURED_S must be those figures, and the README
    # and `mixgail demo --help` must state them.
    default, quick = MEASURED_S["default"], MEASURED_S["quick"]
    size, quick_size = DEMOS[DEFAULT_ENV].default, DEMOS[DEFAULT_ENV].quick
    measured = _flat(ROOT / "docs" / "results" / "demo" / "README.md")
    assert f"`mixgail demo` {default} s" in measured
    assert f"`mixgail demo --quick` ({quick_size.seeds} seeds x {quick_size.steps:,} steps," in measured
    assert f"took {quick} s" in measured
    readme = _flat(ROOT / "README.md")
    assert f"the demo {default} s" in readme
    assert f"`mixgail demo --quick`: {quick} s" in readme
    assert main(["demo", "--help"]) == 0
    help_text = " ".join(capsys.readouterr().out.replace("│", " ").split())  # rich's box edges cut lines
    assert f"{quick} s instead of {default} s" in help_text and MEASURED_LOAD in help_text
    assert "minutes" not in help_text
    # The measured runs are committed: a demo whose size changed since makes the time stale.
    # (read as `mixgail report` reads them, so a run stored once elsewhere and referenced counts)
    runs, _ = find_runs(ROOT / "docs" / "results" / "demo")
    for algo in ("gail", "mixgail"):
        mine = [r for r in runs if r.algo == algo]
        assert len(mine) == size.seeds and {r.budget for r in mine} == {size.steps}, (algo, size)


def test_the_main_job_runs_on_a_built_in_simulator() -> None:
    # The README's first command runs the main job on a built-in sim (one with a scripted driver).
    assert env_profile(DEFAULT_ENV).scripted_driver is not None
    assert DEFAULT_ENV in DEMOS


@pytest.mark.parametrize("env", sorted(DEMOS))
def test_every_demo_is_a_preset_of_its_env_at_both_sizes(env: str) -> None:
    demo = DEMOS[env]
    for quick in (False, True):
        preset = demo.make_preset(quick)
        size = demo.quick if quick else demo.default
        assert preset.env == demo.env_of(quick) and preset.steps == size.steps
        assert preset.title.startswith("Quick demo: " if quick else "Demo: ")
        assert " vs ".join(m.label for m in preset.methods) in preset.title  # names only what runs
        assert {m.algo for m in preset.methods} >= {"gail", "mixgail"}
        assert preset.expert_train_steps == size.expert_train_steps
    assert demo.quick.seeds * demo.quick.steps < demo.default.seeds * demo.default.steps


def test_sizes_and_envs_write_into_separate_directories(tmp_path: Path) -> None:
    places = {demo_out(tmp_path, env, quick) for env in DEMOS for quick in (False, True)}
    assert len(places) == 2 * len(DEMOS)
    assert demo_out(tmp_path, DEFAULT_ENV, False) == tmp_path  # `mixgail demo` writes into runs/demo
    assert demo_out(tmp_path, DEFAULT_ENV, True) == tmp_path / "quick"
    assert demo_out(tmp_path, "Pendulum-v1", False) == tmp_path / "Pendulum-v1"
    assert demo_out(tmp_path, "mixgail/RCCar-v0", True) == tmp_path / "mixgail-RCCar-v0" / "quick"


def test_an_env_without_a_demo_is_a_one_line_error(tmp_path: Path, capsys) -> None:
    with pytest.raises(MixgailError, match="no demo for 'CartPole-v1'; demos: "):
        demo_for("CartPole-v1")
    assert main(["demo", "--env", "CartPole-v1", "--out", str(tmp_path / "d")]) != 0
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "no demo for 'CartPole-v1'" in err
    assert not (tmp_path / "d").exists()  # refused before anything is written


# -- fresh runs, the same data on every host (issue 28, item 4) ---------------------------------


def _shipped(tmp_path: Path, monkeypatch, expert: bool = False) -> Path:
    """A sources folder like the shipped ones, for RCCar-v0, under tmp_path."""
    from mixgail.experiments import demo as demo_module

    monkeypatch.setattr(demo_module, "SOURCES_DIR", tmp_path / "shipped")
    folder = demo_module.sources_of(ENV_RC)
    folder.mkdir(parents=True)
    (folder / "policy_4096.pt").write_bytes(b"negative")
    (folder / "negative_source.json").write_text(json.dumps(
        {"checkpoint": "undertrained_ppo/checkpoints/policy_4096.pt", "return_mean": 0.5, "crash_rate": 1.0,
         "reason": "r", "candidates": []}))
    (folder / "sources.json").write_text(json.dumps({"env": ENV_RC, "env_kwargs": {}, "note": "n"}))
    if expert:
        (folder / "expert_ppo").mkdir()
        for name in ("policy.pt", "policy_best.pt"):
            (folder / "expert_ppo" / name).write_bytes(name.encode())
    return folder


ENV_RC = "mixgail/RCCar-v0"


def test_the_shipped_sources_go_into_an_empty_data_directory_and_never_over_data(tmp_path, monkeypatch) -> None:
    from mixgail.experiments.demo import place_sources

    _shipped(tmp_path, monkeypatch, expert=True)
    data = tmp_path / "run" / "data"
    placed = place_sources(ENV_RC, data)
    assert {p.relative_to(data).as_posix() for p in placed} == {
        "undertrained_ppo/checkpoints/policy_4096.pt", "negative_source.json", "expert_ppo/policy.pt",
        "expert_ppo/policy_best.pt"}
    record = json.loads((data / "negative_source.json").read_text())
    assert record["checkpoint"] == str(data / "undertrained_ppo" / "checkpoints" / "policy_4096.pt")
    assert record["shipped"].endswith("mixgail-RCCar-v0/policy_4096.pt")
    assert (data / "undertrained_ppo" / "checkpoints" / "policy_4096.pt").read_bytes() == b"negative"
    assert place_sources(ENV_RC, data) == []  # a second time: the directory has its sources
    # A data directory with its own data gets nothing, and nothing of it is touched.
    own = tmp_path / "own" / "data"
    (own / "negative_40").mkdir(parents=True)
    (own / "expert_40").mkdir()
    assert place_sources(ENV_RC, own) == [] and sorted(p.name for p in own.iterdir()) == ["expert_40", "negative_40"]
    # Other env settings than the sources were made with: the data phase makes its own.
    assert place_sources(ENV_RC, tmp_path / "kw" / "data", {"track": "other"}) == []


def test_the_data_phase_reuses_the_placed_negative_source(tmp_path, monkeypatch) -> None:
    from mixgail.experiments.datasets import negative_source
    from mixgail.experiments.demo import place_sources

    _shipped(tmp_path, monkeypatch)
    data = tmp_path / "run" / "data"
    place_sources(ENV_RC, data)
    # No PPO run: the shipped checkpoint is the source (train_steps=0 would fail to train).
    assert negative_source(ENV_RC, data, 0) == data / "undertrained_ppo" / "checkpoints" / "policy_4096.pt"


def test_every_demo_runs_on_the_demo_stage_with_its_shipped_sources(tmp_path, monkeypatch) -> None:
    from mixgail.experiments import runner
    from mixgail.experiments.demo import run_demo
    from mixgail.experiments.stage import DEMO

    _shipped(tmp_path, monkeypatch)
    seen = {}

    def fake(preset, seeds, out, **kwargs):
        seen.update(kwargs, out=out, data=sorted(p.name for p in (out / "data").iterdir()))
        raise MixgailError("stop")

    monkeypatch.setattr(runner, "run_experiment", fake)
    with pytest.raises(MixgailError, match="stop"):
        run_demo(tmp_path / "d", quick=True)  # the main job's --quick runs on RCCar-v0
    assert seen["draw"] == DEMO and seen["out"] == tmp_path / "d" / "quick"
    assert seen["data"] == ["draw.json", "negative_source.json", "undertrained_ppo"]
    assert json.loads((tmp_path / "d" / "quick" / "stage.json").read_text())["stage"] == "demo"


@pytest.mark.parametrize("env", sorted({demo.env_of(q) for demo in DEMOS.values() for q in (False, True)}))
def test_the_shipped_sources_are_policies_of_their_env_made_on_the_demo_draw(env: str) -> None:
    from mixgail.experiments.demo import sources_of
    from mixgail.experiments.stage import DEMO
    from mixgail.nets.policy import Policy

    folder = sources_of(env)
    if not folder.is_dir():
        pytest.skip(f"no shipped sources for {env}: its demo makes its own data (docs/results/demo/README.md)")
    made = json.loads((folder / "sources.json").read_text())
    assert made["env"] == env and made["draw"] == DEMO.to_dict() and made["command"] and made["commit"]
    assert sorted(made["files"]) == sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*")
                                           if p.is_file() and p.name != "sources.json")
    record = json.loads((folder / "negative_source.json").read_text())
    for name in [Path(record["checkpoint"]).name] + [f for f in made["files"] if f.startswith("expert_ppo/")]:
        Policy.load(folder / name, env_id=env)  # weights only, a policy of this env



def test_the_published_demo_is_a_fresh_run_of_the_demo_stage() -> None:
    from mixgail.experiments.stage import DEMO

    runs, _ = find_runs(ROOT / "docs" / "results" / "demo")
    main_runs = [r for r in runs if r.env == DEFAULT_ENV]
    assert main_runs and {r.eval_seeds[0] for r in main_runs} == {DEMO.eval_seed}
    size = DEMOS[DEFAULT_ENV].default
    assert {r.seed for r in main_runs} == set(DEMO.train_seeds(size.seeds))
    stage = json.loads((ROOT / "docs" / "results" / "demo" / "stage.json").read_text())
    assert (stage["stage"], stage["draw"]) == (DEMO.stage, DEMO.index)
