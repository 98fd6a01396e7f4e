"""Twin runs: a column whose config equals an earlier column's but for the label is trained once
and copied, relabelled, with a note that it is a copy; a twin already started trains itself."""

from __future__ import annotations

import dataclasses
import json

import pytest

from mixgail.checkpoint import load_checkpoint
from mixgail.experiments import presets
from mixgail.experiments.presets import MethodSpec, make_preset
from mixgail.experiments.runner import run_experiment
from mixgail.experiments.sweep import RunSpec
from mixgail.experiments.twins import TWIN_FILE, find_twins, split_twins

ENV = "mixgail/RCCar-v0"
TINY = {"num_envs": 4, "rollout_steps": 32, "eval_every": 128, "eval_episodes": 2, "critic_epochs": 1}


def _spec(run_dir: str, label: str, **config) -> RunSpec:
    return RunSpec(run_dir, {"label": label, "algo": "gail", "seed": 0, **config})


def test_twins_are_the_same_config_but_for_the_label(tmp_path) -> None:
    a, b = _spec("a/seed_0", "GAIL"), _spec("b/seed_0", "GAIL (tuned)")
    c = _spec("c/seed_0", "GAIL (other)", absorbing=True)
    d = _spec("d/seed_1", "GAIL (tuned)", seed=1)
    assert find_twins([a, b, c, d]) == {"b/seed_0": a}
    expert = RunSpec("e/seed_0", {"label": "GAIL", "algo": "gail", "seed": 0}, kind="expert")
    assert find_twins([a, expert]) == {}  # another kind of run is never a twin
    started = tmp_path / "b" / "seed_0"
    started.mkdir(parents=True)
    (started / "progress.csv").write_text("env_steps\n")
    b_here = _spec(str(started), "GAIL (tuned)")
    train, copies = split_twins([a, b_here])
    assert train == [a, b_here] and copies == []  # a started twin resumes itself


def _twinned_preset():
    """The matrix at tiny sizes with GAIL twice, under two labels, and MixGAIL once."""
    base = make_preset("matrix", ENV, steps=256, pairs=64)
    gail = next(m for m in base.methods if m.algo == "gail")
    mix = next(m for m in base.methods if m.algo == "mixgail")
    twin = MethodSpec("GAIL (again)", "gail", gail.expert_pairs, overrides=dict(gail.overrides))
    return dataclasses.replace(base, methods=(gail, twin, mix))


@pytest.fixture(scope="module")
def twinned(tmp_path_factory):
    """A preset with GAIL twice under two labels and MixGAIL once, at tiny sizes."""
    mp = pytest.MonkeyPatch()
    mp.setitem(presets.NEGATIVE_TRAIN_STEPS, ENV, 2048)
    out = tmp_path_factory.mktemp("twins") / "exp"
    try:
        preset = _twinned_preset()
        lines: list[str] = []
        _, results = run_experiment(preset, 1, out, overrides=TINY, workers=2, show_progress=False, log=lines.append)
        return out, results, lines
    finally:
        mp.undo()


def test_the_twin_is_trained_once_and_copied_relabelled(twinned) -> None:
    out, results, lines = twinned
    trained = {r.run_dir for r in results}
    assert str(out / "gail-again" / "seed_0") not in trained and str(out / "gail" / "seed_0") in trained
    assert any("the same run as" in line for line in lines)
    twin, source = out / "gail-again" / "seed_0", out / "gail" / "seed_0"
    assert json.loads((twin / TWIN_FILE).read_text())["run"] == str(source)
    assert json.loads((twin / "config.json").read_text())["label"] == "GAIL (again)"
    assert load_checkpoint(twin / "checkpoint.pt")["config"]["label"] == "GAIL (again)"
    assert load_checkpoint(twin / "policy.pt")["metadata"]["label"] == "GAIL (again)"
    assert load_checkpoint(source / "policy.pt")["metadata"]["label"] == "GAIL"
    assert (twin / "progress.csv").read_bytes() == (source / "progress.csv").read_bytes()
    assert (twin / "done.json").exists()
    assert "GAIL (again)'s runs are copies of GAIL's" in (out / "table.md").read_text()
    assert not [p for p in out.rglob(".*") if p.name != ".lock"]  # no temporary copy left


def test_a_rerun_skips_the_copy_as_a_finished_run(twinned) -> None:
    out, _, _ = twinned
    before = (out / "gail-again" / "seed_0" / "progress.csv").stat().st_mtime_ns
    mp = pytest.MonkeyPatch()
    mp.setitem(presets.NEGATIVE_TRAIN_STEPS, ENV, 2048)
    try:
        preset = _twinned_preset()
        _, results = run_experiment(preset, 1, out, overrides=TINY, workers=2, show_progress=False, log=lambda _: None)
    finally:
        mp.undo()
    assert {r.status for r in results} == {"skipped"}
    assert (out / "gail-again" / "seed_0" / "progress.csv").stat().st_mtime_ns == before


def test_a_published_twin_keeps_its_note_and_the_report_its_line(twinned, tmp_path) -> None:
    from mixgail.experiments.publish import publish
    from mixgail.experiments.report import write_report

    out, _, _ = twinned
    dest = tmp_path / "published"
    publish(out, dest)
    note = json.loads((dest / "runs" / "gail-again" / "seed_0" / TWIN_FILE).read_text())
    assert note["run"] == "../../gail/seed_0" and note["label"] == "GAIL"
    assert not (dest / "runs" / "gail" / "seed_0" / TWIN_FILE).exists()
    write_report(dest)
    assert "GAIL (again)'s runs are copies of GAIL's" in (dest / "table.md").read_text()
