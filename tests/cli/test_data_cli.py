"""`mixgail collect` and `mixgail datasets ...` through mixgail.cli.main, bad input included."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch

from mixgail.cli import main
from mixgail.data.demonstrations import load_demonstrations
from mixgail.nets.policy import Policy

WALL_ID = "mixgail-test/CliWall-v0"


class WallEnv(gym.Env):
    """x += 0.3 * a; |x| > 1 is a crash (terminated, info collision). 40-step limit."""

    observation_space = gym.spaces.Box(-np.inf, np.inf, (2,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.x = 0.0
        return np.array([self.x, 0.0], np.float32), {"collision": False}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        self.x += 0.3 * float(np.asarray(action).reshape(-1)[0])
        crashed = abs(self.x) > 1.0
        return np.array([self.x, 1.0], np.float32), 1.0, crashed, False, {"collision": crashed}


if WALL_ID not in gym.registry:
    gym.register(WALL_ID, entry_point=WallEnv, max_episode_steps=40)


def run(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    code = main(list(args))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def assert_one_line_error(code: int, err: str, *fragments: str) -> None:
    assert code == 1
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    for fragment in fragments:
        assert fragment in lines[0], err


@pytest.fixture
def pendulum_ckpt(tmp_path: Path) -> Path:
    torch.manual_seed(0)
    path = tmp_path / "pendulum.pt"
    Policy("Pendulum-v1", 3, 1, [-2.0], [2.0], hidden=(16,)).save(path, metadata={"env_steps": 500})
    return path


def collect_args(ckpt: Path, out: Path, *extra: str, pairs: str = "300", env: str = "Pendulum-v1") -> list[str]:
    return ["collect", "--env", env, "--policy", str(ckpt), "--pairs", pairs, "--label", "expert",
            "--seed", "0", "--out", str(out), *extra]  # fmt: skip


def test_collect_then_info(tmp_path: Path, capsys: pytest.CaptureFixture[str], pendulum_ckpt: Path) -> None:
    out = tmp_path / "expert"
    code, stdout, err = run(capsys, *collect_args(pendulum_ckpt, out))
    assert code == 0, err
    assert "300 expert pairs" in stdout
    demos = load_demonstrations(out, env="Pendulum-v1")
    assert demos.num_pairs == 300 and demos.num_episodes == 2 and demos.episodes[-1].cut
    code, stdout, err = run(capsys, "datasets", "info", str(out))
    assert code == 0, err
    for text in ("pairs", "300", "episodes", "expert", "Pendulum-v1", "mean return", "min return",
                 "max return", "mean length", "200", "crash rate", "0.0%", "env_steps=500"):  # fmt: skip
        assert text in stdout, text


def test_crashed_only_through_the_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    torch.manual_seed(0)
    ckpt = tmp_path / "wall.pt"
    Policy(WALL_ID, 2, 1, [-1.0], [1.0], hidden=(8,), log_std_init=0.0).save(ckpt)
    out = tmp_path / "neg"
    args = collect_args(ckpt, out, "--crashed-only", "--num-envs", "2", pairs="150", env=WALL_ID)
    args[args.index("expert")] = "negative"
    code, _, err = run(capsys, *args)
    assert code == 0, err
    demos = load_demonstrations(out)
    assert demos.num_pairs == 150 and demos.crash_rate == 1.0 and demos.label == "negative"


def test_existing_output_needs_force(tmp_path: Path, capsys: pytest.CaptureFixture[str], pendulum_ckpt: Path) -> None:
    out = tmp_path / "expert"
    assert run(capsys, *collect_args(pendulum_ckpt, out, pairs="50"))[0] == 0
    before = (out / "main_data.hdf5").read_bytes()
    code, _, err = run(capsys, *collect_args(pendulum_ckpt, out, pairs="80"))
    assert_one_line_error(code, err, "already exists", "--force")
    assert (out / "main_data.hdf5").read_bytes() == before
    assert run(capsys, *collect_args(pendulum_ckpt, out, "--force", pairs="80"))[0] == 0
    assert load_demonstrations(out).num_pairs == 80


@pytest.mark.parametrize("pairs", ["0", "-5"])
def test_non_positive_pairs(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], pendulum_ckpt: Path, pairs: str
) -> None:
    code, _, err = run(capsys, *collect_args(pendulum_ckpt, tmp_path / "d", pairs=pairs))
    assert_one_line_error(code, err, "--pairs must be > 0")
    assert not (tmp_path / "d").exists()


def test_checkpoint_from_another_env(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    wrong = tmp_path / "wall.pt"
    Policy(WALL_ID, 2, 1, [-1.0], [1.0]).save(wrong)
    code, _, err = run(capsys, *collect_args(wrong, tmp_path / "d"))
    assert_one_line_error(code, err, str(wrong), "does not match")
    same_shapes = tmp_path / "other.pt"
    Policy("MountainCarContinuous-v0", 3, 1, [-1.0], [1.0]).save(same_shapes)
    code, _, err = run(capsys, *collect_args(same_shapes, tmp_path / "d"))
    assert_one_line_error(code, err, "is a policy for MountainCarContinuous-v0, not for Pendulum-v1")
    assert not (tmp_path / "d").exists()


def test_corrupt_checkpoint(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    code, _, err = run(capsys, *collect_args(bad, tmp_path / "d"))
    assert_one_line_error(code, err, "corrupt or truncated")


def test_source_that_never_crashes(tmp_path: Path, capsys: pytest.CaptureFixture[str], pendulum_ckpt: Path) -> None:
    code, _, err = run(capsys, *collect_args(pendulum_ckpt, tmp_path / "d", "--crashed-only", "--max-env-steps", "500"))
    *progress, last = err.strip().splitlines()  # the progress lines, then the one-line error
    assert all(line.startswith("collect expert: ") for line in progress), err
    assert_one_line_error(code, last, "gave up after", "0 crashed")
    assert not (tmp_path / "d").exists()


def test_info_on_bad_datasets(tmp_path: Path, capsys: pytest.CaptureFixture[str], pendulum_ckpt: Path) -> None:
    code, _, err = run(capsys, "datasets", "info", str(tmp_path / "missing"))
    assert_one_line_error(code, err, "dataset not found")
    out = tmp_path / "expert"
    assert run(capsys, *collect_args(pendulum_ckpt, out, pairs="50"))[0] == 0
    data = out / "main_data.hdf5"
    data.write_bytes(data.read_bytes()[:1000])  # truncated
    code, _, err = run(capsys, "datasets", "info", str(out))
    assert_one_line_error(code, err, str(out), "corrupt or truncated")


def test_export_minari(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], pendulum_ckpt: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import minari

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "store"))
    out = tmp_path / "expert"
    assert run(capsys, *collect_args(pendulum_ckpt, out, pairs="50"))[0] == 0
    code, stdout, err = run(capsys, "datasets", "export-minari", str(out), "--id", "mixgail/pend-expert-v0")
    assert code == 0, err
    assert minari.load_dataset("mixgail/pend-expert-v0").total_steps == 50
    code, _, err = run(capsys, "datasets", "export-minari", str(out), "--id", "mixgail/pend-expert-v0")
    assert_one_line_error(code, err, "already exists")
