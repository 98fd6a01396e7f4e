"""Experiments rerun over existing runs: the same settings continue, other settings are refused."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mixgail.data.demonstrations import save_demonstrations
from mixgail.errors import MixgailError
from mixgail.experiments.runner import changed_settings, check_existing_runs
from mixgail.experiments.sweep import RunSpec, is_done, run_sweep
from mixgail.trainers.config import AdversarialConfig


@pytest.fixture(scope="module")
def finished(tmp_path_factory, pendulum_expert) -> RunSpec:
    """One short GAIL run, finished in its directory."""
    root = tmp_path_factory.mktemp("exp")
    save_demonstrations(pendulum_expert, root / "expert")
    config = AdversarialConfig(label="GAIL", algo="gail", env="Pendulum-v1", steps=256, num_envs=4, rollout_steps=64,
                               eval_every=256, eval_episodes=2, critic_epochs=1, expert=str(root / "expert"))
    spec = RunSpec(str(root / "gail" / "seed_0"), config.to_dict())
    run_sweep([spec], workers=1, show_progress=False, log=lambda m: None)
    assert is_done(spec.run_dir)
    return spec


def _with(spec: RunSpec, **changes) -> RunSpec:
    return RunSpec(spec.run_dir, {**spec.config, **changes})


def test_same_settings_pass_and_changed_ones_are_named(finished: RunSpec) -> None:
    assert changed_settings(finished) == []
    check_existing_runs([finished])  # the same preset continues: no error
    changed = _with(finished, max_kl=0.02, steps=512)
    assert changed_settings(changed) == ["max_kl (0.01 -> 0.02)", "steps (256 -> 512)"]
    with pytest.raises(MixgailError, match=r"seed_0 was made with other settings: max_kl \(0.01 -> 0.02\), "
                                           r"steps \(256 -> 512\); use another --out, or --force"):
        check_existing_runs([changed, finished])
    assert is_done(finished.run_dir)  # nothing was touched


def test_a_field_newer_than_the_run_counts_only_when_it_is_not_its_default(finished: RunSpec, tmp_path) -> None:
    run_dir = tmp_path / "old"
    run_dir.mkdir()
    stored = json.loads((Path(finished.run_dir) / "config.json").read_text())
    del stored["absorbing"]  # written before the field existed
    (run_dir / "config.json").write_text(json.dumps(stored))
    old = RunSpec(str(run_dir), finished.config)
    assert changed_settings(old) == []
    assert changed_settings(_with(old, absorbing=True)) == ["absorbing (not set -> True)"]


def test_force_deletes_only_the_changed_runs(finished: RunSpec, tmp_path) -> None:
    same, other = tmp_path / "same", tmp_path / "other"
    for d in (same, other):
        d.mkdir()
        (d / "config.json").write_text((Path(finished.run_dir) / "config.json").read_text())
    lines: list[str] = []
    check_existing_runs([RunSpec(str(same), finished.config), _with(RunSpec(str(other), finished.config), seed=3)],
                        force=True, log=lines.append)
    assert same.exists() and not other.exists()
    assert lines == [f"--force: deleting {other} (made with other settings: seed (0 -> 3))"]


def test_a_run_older_than_a_changed_default_is_compared_with_the_old_default(tmp_path) -> None:
    """cor_offset's default became 0.5; a MixGAIL run recorded before the field existed ran
    with 0, so today's default is a change for it and an explicit 0 is not."""
    config = AdversarialConfig(label="MG", algo="mixgail", env="Pendulum-v1", steps=256, expert="e", negative="n")
    assert config.cor_offset == 0.5
    stored = config.run_dict()
    del stored["cor_offset"]
    (tmp_path / "config.json").write_text(json.dumps(stored))
    today = RunSpec(str(tmp_path), config.to_dict())
    assert changed_settings(today) == ["cor_offset (not set -> 0.5)"]
    assert changed_settings(_with(today, cor_offset=0.0)) == []
    assert AdversarialConfig.from_saved(stored).cor_offset == 0.0  # what a resume compares against
    assert AdversarialConfig.from_saved(config.to_dict()).cor_offset == 0.5
