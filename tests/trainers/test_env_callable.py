"""The Python API takes an env id or a callable that makes an env (wrappers); nothing else."""

from __future__ import annotations

import json

import gymnasium as gym
import pytest

import mixgail
from mixgail.errors import MixgailError

SMALL = dict(steps=256, num_envs=2, rollout_steps=128, eval_every=256, eval_episodes=2, critic_epochs=1,
             disc_minibatch=128, seed=0)


class CountingWrapper(gym.Wrapper):
    """Counts the steps taken through it (so the test sees that the wrapper is used)."""

    steps = 0

    def step(self, action):
        CountingWrapper.steps += 1
        return self.env.step(action)


def test_gail_trains_in_the_env_a_callable_makes(tmp_path, pendulum_expert) -> None:
    CountingWrapper.steps = 0
    run = mixgail.GAIL(lambda: CountingWrapper(gym.make("Pendulum-v1")), pendulum_expert, out_dir=tmp_path / "run", **SMALL)
    run.train()
    assert CountingWrapper.steps >= 256  # the rollout (and the evaluation) stepped the wrapper
    config = json.loads((tmp_path / "run" / "config.json").read_text())
    assert config["env"] == "Pendulum-v1"  # the id of the env the callable makes


def test_mixgail_takes_a_callable_too(pendulum_expert, pendulum_negative) -> None:
    run = mixgail.MixGAIL(lambda: gym.make("Pendulum-v1"), pendulum_expert, pendulum_negative, **SMALL)
    assert run.train()["eval_return"] < 0


@pytest.mark.parametrize("env", [gym.make("Pendulum-v1"), 3], ids=["instance", "int"])
def test_an_env_instance_is_refused_with_what_is_accepted(env, tmp_path, pendulum_expert) -> None:
    with pytest.raises(MixgailError) as err:
        mixgail.GAIL(env, pendulum_expert, out_dir=tmp_path / "run", **SMALL)
    message = str(err.value)
    assert "\n" not in message
    assert "Gymnasium env id" in message and "callable that makes an env" in message
    assert not (tmp_path / "run").exists()


def test_a_callable_that_returns_no_env_is_one_line(tmp_path, pendulum_expert) -> None:
    with pytest.raises(MixgailError, match="returned 'Pendulum-v1', not a gymnasium.Env") as err:
        mixgail.GAIL(lambda: "Pendulum-v1", pendulum_expert, out_dir=tmp_path / "run", **SMALL)
    assert "\n" not in str(err.value)
    assert not (tmp_path / "run").exists()


def test_a_callable_of_another_env_is_refused(tmp_path, pendulum_expert) -> None:
    with pytest.raises(MixgailError, match="collected on Pendulum-v1, but the env callable makes MountainCarContinuous-v0"):
        mixgail.GAIL(lambda: gym.make("MountainCarContinuous-v0"), pendulum_expert, out_dir=tmp_path / "run", **SMALL)
    assert not (tmp_path / "run").exists()


def test_env_ids_still_work(pendulum_expert) -> None:
    run = mixgail.GAIL("Pendulum-v1", pendulum_expert, **SMALL)
    assert run.config.env == "Pendulum-v1"


def test_a_callable_of_an_unregistered_env_is_checked_by_shapes(pendulum_expert) -> None:
    from gymnasium.envs.classic_control.pendulum import PendulumEnv

    run = mixgail.GAIL(lambda: gym.wrappers.TimeLimit(PendulumEnv(), 200), pendulum_expert, **SMALL)
    assert run.config.env == ""  # no spec: nothing to compare the data's env id with
    assert run.train()["env_steps"] == 256
