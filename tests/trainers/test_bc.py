"""The BC run: files it writes, columns, determinism, a loadable policy; BC that drives."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from mixgail.data.collect import DemoSource, collect_demonstrations
from mixgail.data.demonstrations import Demonstrations
from mixgail.envs.make import make_vec_env
from mixgail.evaluation import eval_protocol, reference_from_driver
from mixgail.errors import MixgailError
from mixgail.logging import read_progress
from mixgail.nets.policy import Policy
from mixgail.trainers.bc import BC_COLUMNS, train_bc
from mixgail.trainers.bc_config import BCConfig


def swing_up(obs: np.ndarray) -> np.ndarray:
    """Pendulum-v1 energy pumping + PD hold near upright (mean return about -150)."""
    cos, sin, w = obs[:, 0], obs[:, 1], obs[:, 2]
    energy = 0.5 * w**2 + 15.0 * (cos - 1.0)  # dE/dt = 3 u w in Pendulum-v1's dynamics
    pump = np.clip(-energy * np.sign(w + 1e-6), -2, 2)
    hold = np.clip(-10.0 * np.arctan2(sin, cos) - 2.0 * w, -2, 2)
    return np.where(cos > 0.85, hold, pump)[:, None].astype(np.float32)


def pendulum_expert(pairs: int = 2000) -> Demonstrations:
    env = make_vec_env("Pendulum-v1", 1)
    try:
        demos = collect_demonstrations(env, DemoSource("swing-up", driver=swing_up), pairs, "expert", 0, "Pendulum-v1")
    finally:
        env.close()
    # The score reference `mixgail collect` measures for an expert dataset.
    reference = reference_from_driver("Pendulum-v1", lambda env: swing_up, "swing-up", eval_protocol("Pendulum-v1").seeds)
    return dataclasses.replace(demos, score_reference=reference)


def test_bc_run_writes_its_files(tmp_path: Path) -> None:
    expert = pendulum_expert()
    config = BCConfig(env="Pendulum-v1", steps=60, eval_every=20, eval_episodes=2, batch_size=128, lr=1e-3)
    policy, last = train_bc(config, tmp_path / "run", expert=expert)
    run = tmp_path / "run"
    saved = json.loads((run / "config.json").read_text())
    assert saved["algo"] == "bc" and saved["steps"] == 60
    assert saved["eval_seeds"] == list(eval_protocol("Pendulum-v1", 2).seeds)
    assert saved["score_reference"] == expert.score_reference.restricted(tuple(saved["eval_seeds"])).to_dict()
    rows = read_progress(run / "progress.csv")
    assert list(rows[0])[: len(BC_COLUMNS)] == BC_COLUMNS
    assert [float(r["bc_steps"]) for r in rows] == [0, 20, 40, 60]
    assert all(float(r["env_steps"]) == 0 for r in rows)
    assert all(np.isfinite(float(r["eval_return"])) for r in rows)
    assert float(rows[-1]["bc/loss"]) < float(rows[0]["bc/loss"])
    assert any((run / "tb").iterdir())
    loaded = Policy.load(run / "policy.pt", env_id="Pendulum-v1")
    obs = expert.obs[:8]
    np.testing.assert_array_equal(loaded.act(obs, deterministic=True), policy.act(obs, deterministic=True))
    assert loaded.metadata["bc_steps"] == 60 and loaded.metadata["env_steps"] == 0


def test_same_seed_same_progress(tmp_path: Path) -> None:
    expert = pendulum_expert(600)

    def progress(name: str) -> list[dict[str, str]]:
        config = BCConfig(env="Pendulum-v1", steps=30, eval_every=15, eval_episodes=1, batch_size=64, seed=4)
        train_bc(config, tmp_path / name, expert=expert)
        rows = read_progress(tmp_path / name / "progress.csv")
        return [{k: v for k, v in r.items() if not k.startswith("time/")} for r in rows]

    assert progress("a") == progress("b")


def test_a_resumed_run_ends_where_an_unstopped_one_does(tmp_path: Path) -> None:
    # 600 pairs in batches of 64: the stop at 20 steps falls inside the third epoch, so the
    # minibatch stream's position is part of what must come back.
    expert = pendulum_expert(600)
    config = BCConfig(env="Pendulum-v1", steps=45, eval_every=15, eval_episodes=1, batch_size=64, seed=3)
    whole, _ = train_bc(config, tmp_path / "whole", expert=expert)
    train_bc(config.replace(steps=20), tmp_path / "split", expert=expert)
    assert (tmp_path / "split" / "checkpoint.pt").is_file()
    with pytest.raises(MixgailError, match=r"other settings \(lr 0\.0003 -> 0\.01\)"):
        train_bc(config.replace(lr=1e-2), tmp_path / "split", expert=expert, resume=True)
    resumed, _ = train_bc(config, tmp_path / "split", expert=expert, resume=True)
    whole_state, resumed_state = whole.state_dict(), resumed.state_dict()
    assert list(whole_state) == list(resumed_state)
    for key, value in whole_state.items():  # weights, normaliser statistics and its extra state
        same = np.array_equal(value.numpy(), resumed_state[key].numpy()) if hasattr(value, "numpy") \
            else value == resumed_state[key]
        assert same, key
    rows = {name: {float(r["bc_steps"]): r for r in read_progress(tmp_path / name / "progress.csv")}
            for name in ("whole", "split")}
    assert sorted(rows["whole"]) == [0, 15, 30, 45] and sorted(rows["split"]) == [0, 15, 20, 30, 45]
    for step in (0, 15, 30, 45):  # the same evaluations (the row at 20 ended the first budget)
        assert rows["split"][step]["eval_return"] == rows["whole"][step]["eval_return"], step


def test_config_and_dataset_checks(tmp_path: Path) -> None:
    with pytest.raises(MixgailError, match="--steps must be > 0"):
        BCConfig(steps=0)
    with pytest.raises(MixgailError, match="--lr must be > 0"):
        BCConfig(lr=-1.0)
    with pytest.raises(MixgailError, match="needs an expert dataset"):
        train_bc(BCConfig(env="Pendulum-v1", steps=1), None)
    expert = pendulum_expert(200)
    episodes = tuple(dataclasses.replace(e, label="negative") for e in expert.episodes)
    negative = dataclasses.replace(expert, label="negative", episodes=episodes)
    with pytest.raises(MixgailError, match="labelled 'negative', not 'expert'"):
        train_bc(BCConfig(env="Pendulum-v1", steps=1), None, expert=negative)


@pytest.mark.slow
def test_bc_learns_the_pendulum_swing_up(tmp_path: Path) -> None:
    expert = pendulum_expert(10_000)
    config = BCConfig(env="Pendulum-v1", steps=4000, eval_every=4000, eval_episodes=10, lr=1e-3)
    _, last = train_bc(config, None, expert=expert)
    assert last["scaled_performance"] > 0.8, last


def test_bc_on_scripted_rccar_data_drives() -> None:
    """The paper's RC-car expert size (4,510 pairs): the cloned policy completes the circuit."""
    from mixgail.data.collect import collect

    expert = collect("RCCar-v0", "scripted", 4510, "expert", seed=0, num_envs=4)
    assert expert.crash_rate == 0.0 and expert.mean_return > 0
    config = BCConfig(env="RCCar-v0", steps=500, eval_every=500, eval_episodes=4, lr=1e-3)
    _, last = train_bc(config, None, expert=expert)
    assert last["scaled_performance"] >= 0.95, last
    assert last["eval/progress_mean"] >= 0.95, last
