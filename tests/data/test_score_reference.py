"""Score references: measured when an expert dataset is made, stored, copied into runs; the
expert scores 1.0 on its own reference."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from mixgail.cli import main
from mixgail.data.collect import collect
from mixgail.data.demonstrations import load_demonstrations, save_demonstrations
from mixgail.data.score_reference import ScoreReference, source_from_record
from mixgail.envs.scripted import make_scripted_driver
from mixgail.errors import MixgailError
from mixgail.evaluation import eval_protocol, evaluate, run_episodes
from mixgail.nets.policy import Policy
from mixgail.trainers.scaling import score_reference_for_run

RCCAR = "mixgail/RCCar-v0"


@pytest.fixture(scope="module")
def rccar_expert(tmp_path_factory: pytest.TempPathFactory) -> Path:
    demos = collect(RCCAR, "scripted", 300, "expert", seed=0)
    return save_demonstrations(demos, tmp_path_factory.mktemp("data") / "expert")


def test_collect_measures_stores_and_reloads_the_reference(rccar_expert: Path) -> None:
    demos = load_demonstrations(rccar_expert)
    ref = demos.score_reference
    assert ref is not None and ref.eval_seeds == eval_protocol(RCCAR).seeds and ref.episodes == 10
    assert ref.source == "scripted(speed_scale=1)" and len(ref.expert_returns) == len(ref.random_returns) == 10
    assert ref.expert_return > ref.random_return
    meta = json.loads((rccar_expert / "metadata.json").read_text())
    assert ScoreReference.from_dict(meta["mixgail"]["score_reference"]) == ref


def test_the_scripted_expert_scores_one_on_its_own_reference(rccar_expert: Path) -> None:
    # Deterministic env and driver on the same start states: exactly 1.0, not just within noise.
    ref = load_demonstrations(rccar_expert).score_reference
    again = run_episodes(RCCAR, lambda env: make_scripted_driver(env), ref.eval_seeds)
    assert ref.scale(again["return_mean"]) == pytest.approx(1.0, abs=1e-9)
    assert ref.scale(ref.random_return) == 0.0


def test_a_policy_expert_scores_one_on_its_own_reference(tmp_path: Path) -> None:
    ckpt = tmp_path / "expert.pt"
    policy = Policy("Pendulum-v1", 3, 1, [-2.0], [2.0], hidden=(16,))
    policy.save(ckpt, metadata={"env_steps": 0})
    demos = collect("Pendulum-v1", str(ckpt), 200, "expert", seed=0)
    ref = demos.score_reference
    assert ref.source == f"checkpoint({ckpt}, deterministic)"
    score = ref.scale(evaluate("Pendulum-v1", Policy.load(ckpt), eval_protocol("Pendulum-v1"))["return_mean"])
    assert score == pytest.approx(1.0, abs=1e-6)


def test_negative_datasets_get_no_reference() -> None:
    assert collect(RCCAR, "scripted", 100, "negative", seed=0).score_reference is None


def test_a_dataset_made_before_references_gets_one_from_its_recorded_source(rccar_expert: Path, tmp_path: Path) -> None:
    old = tmp_path / "old"
    save_demonstrations(_without_reference(load_demonstrations(rccar_expert)), old)
    demos = load_demonstrations(old)
    assert demos.score_reference is None
    assert source_from_record(demos.sources[0]).kind == "scripted"
    ref = score_reference_for_run(demos, eval_protocol(RCCAR))
    assert ref == load_demonstrations(rccar_expert).score_reference
    # Fewer evaluation episodes than stored: the reference restricted to them, exactly.
    five = score_reference_for_run(load_demonstrations(rccar_expert), eval_protocol(RCCAR, 5))
    assert five.eval_seeds == eval_protocol(RCCAR).seeds[:5]
    assert five.expert_return == pytest.approx(np.mean(ref.expert_returns[:5]))


def test_a_source_that_cannot_be_rerun_says_how_to_add_a_reference(rccar_expert: Path, tmp_path: Path, capsys) -> None:
    import dataclasses

    demos = _without_reference(load_demonstrations(rccar_expert))
    episodes = tuple(dataclasses.replace(e, source="a human driver") for e in demos.episodes)
    path = save_demonstrations(dataclasses.replace(demos, episodes=episodes), tmp_path / "human")
    with pytest.raises(MixgailError, match="add-reference"):
        score_reference_for_run(load_demonstrations(path), eval_protocol(RCCAR), where=str(path))
    # Through the CLI: one line, exit 1; then `datasets add-reference --policy scripted` fixes it.
    code = main(["train", "--algo", "gail", "--env", RCCAR, "--expert", str(path), "--steps", "256",
                 "--num-envs", "2", "--rollout-steps", "128", "--out", str(tmp_path / "run")])
    err = capsys.readouterr().err.strip()
    assert code == 1 and err.startswith("error: ") and "add-reference" in err and "\n" not in err
    assert main(["datasets", "add-reference", str(path)]) == 1  # nothing recorded to re-run
    assert "--policy" in capsys.readouterr().err
    assert main(["datasets", "add-reference", str(path), "--policy", "scripted"]) == 0
    assert load_demonstrations(path).score_reference == load_demonstrations(rccar_expert).score_reference


def test_malformed_reference_is_one_line(rccar_expert: Path, tmp_path: Path, capsys) -> None:
    import shutil

    bad = tmp_path / "bad"
    shutil.copytree(rccar_expert, bad)
    meta = json.loads((bad / "metadata.json").read_text())
    meta["mixgail"]["score_reference"]["expert_return"] = "high"
    (bad / "metadata.json").write_text(json.dumps(meta))
    with pytest.raises(MixgailError, match="score_reference"):
        load_demonstrations(bad)
    assert main(["datasets", "info", str(bad)]) == 1
    assert capsys.readouterr().err.count("\n") == 1


def test_eval_episodes_zero_is_refused(rccar_expert: Path, tmp_path: Path, capsys) -> None:
    code = main(["train", "--algo", "gail", "--env", RCCAR, "--expert", str(rccar_expert), "--steps", "256",
                 "--eval-episodes", "0", "--out", str(tmp_path / "run")])
    err = capsys.readouterr().err.strip()
    assert code == 1 and err.startswith("error: ") and "eval-episodes" in err and "\n" not in err


def _without_reference(demos):
    import dataclasses

    return dataclasses.replace(demos, score_reference=None)
