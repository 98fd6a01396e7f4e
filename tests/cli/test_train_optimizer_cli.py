"""`mixgail train --optimizer trpo|ppo`: GAIL and MixGAIL train with PPO; options that do not
fit the optimiser are one-line errors with exit 1, before anything is written."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mixgail.cli import main
from mixgail.data.demonstrations import save_demonstrations
from mixgail.logging import read_progress


@pytest.fixture(scope="module")
def data(tmp_path_factory, pendulum_expert, pendulum_negative) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("data")
    return save_demonstrations(pendulum_expert, root / "expert"), save_demonstrations(pendulum_negative, root / "negative")


def _train(data: tuple[Path, Path], out: Path, algo: str, *extra: str) -> list[str]:
    negative = ["--negative", str(data[1])] if algo != "gail" else []
    return ["train", "--algo", algo, "--env", "Pendulum-v1", "--expert", str(data[0]), *negative,
            "--steps", "384", "--num-envs", "2", "--rollout-steps", "96", "--eval-episodes", "2",
            "--seed", "0", "-q", "--out", str(out), *extra]  # fmt: skip


@pytest.mark.parametrize("algo", ["gail", "mixgail"])
def test_gail_and_mixgail_train_with_ppo(algo, data, tmp_path, capsys) -> None:
    out = tmp_path / algo
    code = main(_train(data, out, algo, "--optimizer", "ppo", "--ppo-epochs", "2", "--ppo-minibatch", "64",
                       "--ppo-lr", "1e-3"))  # fmt: skip
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert captured.out.startswith(f"{algo}: 384 env steps")
    config = json.loads((out / "config.json").read_text())
    assert (config["optimizer"], config["ppo_epochs"], config["ppo_minibatch"], config["ppo_lr"]) == ("ppo", 2, 64, 1e-3)
    assert "max_kl" not in config
    rows = read_progress(out / "progress.csv")
    assert [float(r["env_steps"]) for r in rows] == [0, 192, 384]
    assert all(float(r["policy/epochs"]) > 0 for r in rows[1:])


@pytest.mark.parametrize(
    "algo, extra, message",
    [
        ("gail", ("--ppo-lr", "1e-3"), "--ppo-lr does not apply to --optimizer trpo, which reads"),
        ("mixgail", ("--ppo-epochs", "3"), "--ppo-epochs does not apply to --optimizer trpo"),
        # A setting of another method is refused the same way (issue 30 item 2).
        ("gail", ("--alpha", "3"), "--alpha does not apply to --algo gail, which reads no method settings; it is a "
                                   "setting of --algo mixgail (choose it, or leave --alpha at its default 1.0)"),
        ("mixgail-gradient", ("--cor-offset", "0"), "--cor-offset does not apply to --algo mixgail-gradient, which "
                                                    "reads --eta0, --eta-schedule, --eta-decay; it is a setting of "
                                                    "--algo mixgail"),
        ("gail", ("--optimizer", "ppo", "--max-kl", "0.02"), "--trpo-max-kl does not apply to --optimizer ppo, which reads"),
        ("gail", ("--optimizer", "sgd"), "unknown --optimizer 'sgd'; known: trpo, ppo"),
        ("gail", ("--optimizer", "ppo", "--ppo-clip", "0"), "ppo-clip-range must be > 0"),
        ("gail", ("--optimizer", "ppo", "--ppo-epochs", "0"), "ppo-epochs must be >= 1"),
        ("bc", ("--optimizer", "ppo"), "--optimizer do(es) not apply to --algo bc"),
    ],
)
def test_options_that_do_not_fit_the_optimizer(algo, extra, message, data, tmp_path, capsys) -> None:
    out = tmp_path / "run"
    if algo == "bc":
        args = ["train", "--algo", "bc", "--env", "Pendulum-v1", "--expert", str(data[0]), "--steps", "10",
                "--out", str(out), *extra]  # fmt: skip
    else:
        args = _train(data, out, algo, *extra)
    assert main(args) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and message in err[0], err
    assert not out.exists()


def test_experiment_set_reaches_the_optimizer() -> None:
    """`mixgail experiment --set optimizer=ppo` runs every method with PPO; a PPO setting
    without it is refused up front."""
    from mixgail.experiments.settings import parse_settings
    from mixgail.errors import MixgailError
    from mixgail.experiments.presets import make_preset

    preset = make_preset("table1", "Pendulum-v1")
    assert parse_settings(["optimizer=ppo", "ppo_lr=0.001"], preset) == {"optimizer": "ppo", "ppo_lr": 0.001}
    with pytest.raises(MixgailError, match="ppo-lr does not apply to --optimizer trpo"):
        parse_settings(["ppo_lr=0.001"], preset)
    with pytest.raises(MixgailError, match="--set ppo_epochs: expected int, got 2.5"):
        parse_settings(["optimizer=ppo", "ppo_epochs=2.5"], preset)
