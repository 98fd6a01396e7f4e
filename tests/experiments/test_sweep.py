"""Sweeps: finished runs are skipped, unfinished ones resume, Ray gives the local table."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from mixgail.data.demonstrations import save_demonstrations
from mixgail.experiments.report import build_report, render_markdown
from mixgail.experiments.sweep import RunSpec, is_done, run_sweep
from mixgail.trainers.adversarial import AdversarialTrainer
from mixgail.trainers.config import AdversarialConfig


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory, pendulum_expert, pendulum_negative) -> Path:
    d = tmp_path_factory.mktemp("data")
    save_demonstrations(pendulum_expert, d / "expert")
    save_demonstrations(pendulum_negative, d / "negative")
    return d


def _specs(root: Path, data: Path, steps: int = 512, seeds: int = 2) -> list[RunSpec]:
    specs = []
    for label, algo in (("GAIL", "gail"), ("MixGAIL", "mixgail")):
        for seed in range(seeds):
            config = AdversarialConfig(
                label=label, algo=algo, env="Pendulum-v1", steps=steps, seed=seed, num_envs=4, rollout_steps=64,
                eval_every=256, eval_episodes=2, checkpoint_every=1, critic_epochs=1,
                expert=str(data / "expert"), negative=str(data / "negative") if algo == "mixgail" else "",
            )
            specs.append(RunSpec(str(root / label / f"seed_{seed}"), config.to_dict()))
    return specs


def _strip(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return [{k: v for k, v in row.items() if not k.startswith("time/")} for row in csv.DictReader(f)]


def test_local_sweep_runs_then_skips(tmp_path: Path, data_dir: Path) -> None:
    specs = _specs(tmp_path, data_dir)
    results = run_sweep(specs, workers=2, show_progress=False, log=lambda m: None)
    assert [r.status for r in results] == ["done"] * 4
    assert all(is_done(s.run_dir) for s in specs)
    again = run_sweep(specs, workers=2, show_progress=False, log=lambda m: None)
    assert [r.status for r in again] == ["skipped"] * 4
    report = build_report(tmp_path)
    assert [s.label for s in report.summaries] == ["GAIL", "MixGAIL"]


def test_unfinished_run_resumes_to_the_same_result(tmp_path: Path, data_dir: Path) -> None:
    (spec,) = [s for s in _specs(tmp_path / "a", data_dir, seeds=1) if "MixGAIL" in s.run_dir]
    run_sweep([spec], workers=1, show_progress=False, log=lambda m: None)
    # An interrupted twin: half the budget ran (checkpoint written, no done.json).
    twin_dir = tmp_path / "b" / "MixGAIL" / "seed_0"
    half = AdversarialConfig.from_dict({**spec.config, "steps": 256})
    from mixgail.data.demonstrations import load_demonstrations

    AdversarialTrainer(half, load_demonstrations(half.expert), load_demonstrations(half.negative), twin_dir).train()
    assert not is_done(twin_dir)
    (result,) = run_sweep([RunSpec(str(twin_dir), spec.config)], workers=1, show_progress=False, log=lambda m: None)
    assert result.status == "done"
    rows_full, rows_resumed = _strip(Path(spec.run_dir) / "progress.csv"), _strip(twin_dir / "progress.csv")
    assert [r["env_steps"] for r in rows_resumed] == [r["env_steps"] for r in rows_full]


def test_failed_run_is_retried_once_and_reported(tmp_path: Path, data_dir: Path) -> None:
    spec = _specs(tmp_path, data_dir, seeds=1)[0]
    broken = RunSpec(spec.run_dir, {**spec.config, "expert": str(tmp_path / "missing")})
    (result,) = run_sweep([broken], workers=1, show_progress=False, log=lambda m: None)
    assert result.status == "failed" and result.attempts == 2 and "missing" in result.message


def test_ray_backend_gives_the_local_table(tmp_path: Path, data_dir: Path) -> None:
    pytest.importorskip("ray")
    local, remote = tmp_path / "local", tmp_path / "ray"
    run_sweep(_specs(local, data_dir), backend="local", workers=2, show_progress=False, log=lambda m: None)
    results = run_sweep(_specs(remote, data_dir), backend="ray", workers=2, show_progress=False, log=lambda m: None)
    assert [r.status for r in results] == ["done"] * 4
    assert render_markdown(build_report(remote)) == render_markdown(build_report(local))
