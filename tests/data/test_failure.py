"""Which episodes failed (mixgail/data/failure.py): a termination is not always a crash. On a task
where success ends the episode too (a landing, a car at the flag), the expert's successes stay in
its set and only the failures make negatives."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from mixgail.cli import main
from mixgail.data.collect import DemoSource, collect_demonstrations
from mixgail.data.failure import FailureRule
from mixgail.data.score_reference import ScoreReference
from mixgail.envs.make import make_vec_env
from mixgail.errors import MixgailError

LAND_ID = "mixgail_test/Land-v0"


class LandEnv(gym.Env):
    """A lander on a line, x += 0.5 * a from 0: reaching x >= 2 is a landing (terminated, +10),
    x <= -2 a crash (terminated, -10); -0.1 per step otherwise. No crash flag in the info, as
    most Gymnasium tasks. Time limit 40 steps (registration)."""

    observation_space = gym.spaces.Box(-np.inf, np.inf, (1,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.x = 0.0
        return np.array([self.x], np.float32), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        self.x += 0.5 * float(np.asarray(action).reshape(-1)[0])
        landed, crashed = self.x >= 2.0, self.x <= -2.0
        reward = 10.0 if landed else -10.0 if crashed else -0.1
        return np.array([self.x], np.float32), reward, landed or crashed, False, {"legs_broken": float(crashed)}


if LAND_ID not in gym.registry:
    gym.register(LAND_ID, entry_point=LandEnv, max_episode_steps=40)

# A random policy wanders and times out (about -4); the expert lands in 4 steps (9.7).
REFERENCE = ScoreReference(expert_return=9.7, random_return=-4.0, eval_seeds=(0,), source="test")


def _mixed_driver() -> DemoSource:
    """Sub-env 0 lands (a = +1), sub-env 1 crashes (a = -1), every episode."""
    return DemoSource(name="mixed", driver=lambda obs: np.array([[1.0], [-1.0]], np.float32)[: obs.shape[0]])


def _collect(rule: FailureRule | None, pairs: int = 40, **kwargs):
    env = make_vec_env(LAND_ID, 2)
    try:
        return collect_demonstrations(env, _mixed_driver(), pairs, "expert", 0, LAND_ID, failure=rule, **kwargs)
    finally:
        env.close()


def test_without_a_reference_every_termination_is_a_crash() -> None:
    demos = _collect(None)  # the rule before references: a landing counted as a crash
    assert demos.crash_rate == 1.0


def test_with_the_experts_reference_a_landing_is_a_success() -> None:
    rule = FailureRule.for_env(LAND_ID, reference=REFERENCE)
    assert rule.reference_return == pytest.approx(-4.0 + 0.5 * 13.7)
    demos = _collect(rule)
    crashed = {round(ep.episode_return, 6): ep.crashed for ep in demos.episodes}
    assert crashed == {9.7: False, -10.3: True}
    experts = _collect(rule, successful_only=True)
    assert all(ep.episode_return > 9 and not ep.crashed for ep in experts.episodes)
    assert experts.failures_dropped > 0
    negatives = _collect(rule, crashed_only=True)
    assert all(ep.episode_return < -10 and ep.crashed for ep in negatives.episodes)


def test_a_named_key_or_threshold_overrides_the_defaults() -> None:
    by_key = _collect(FailureRule.for_env(LAND_ID, info_key="legs_broken"), crashed_only=True)
    assert all(ep.episode_return < -10 for ep in by_key.episodes)
    by_return = _collect(FailureRule.for_env(LAND_ID, below_return=0.0), successful_only=True)
    assert all(ep.episode_return > 9 for ep in by_return.episodes)


def test_the_rules_one_by_one() -> None:
    info = {"collision": np.array([1.0, 0.0, np.nan]), "legs": np.array([0.0, 1.0, 1.0])}
    flag = FailureRule()
    assert not flag.failed(False, -100.0, info, 0)  # a truncation never failed
    assert flag.failed(True, 100.0, info, 0) and not flag.failed(True, -100.0, info, 1)  # the env's flag
    assert flag.failed(True, 100.0, info, 2)  # no flag for this episode, no reference: any termination
    relative = FailureRule(reference_return=0.0)
    assert not relative.failed(True, 5.0, info, 2) and relative.failed(True, -5.0, info, 2)
    assert relative.failed(True, 5.0, info, 0)  # the env's flag comes first
    assert FailureRule(terminations_fail=True, reference_return=0.0).failed(True, 5.0, info, 2)
    keyed = FailureRule(info_key="legs")
    assert keyed.failed(True, 100.0, info, 1) and not keyed.failed(True, -100.0, info, 0)
    assert not FailureRule(info_key="absent").failed(True, -100.0, info, 0)
    assert FailureRule(below_return=1.0).failed(True, 0.5, info, 1)
    assert FailureRule.for_env("Hopper-v5", reference=REFERENCE).terminations_fail  # MuJoCo fails by falling
    assert not FailureRule.for_env(LAND_ID, reference=REFERENCE).terminations_fail


@pytest.mark.parametrize("kwargs, message", [
    ({"info_key": "a", "below_return": 1.0}, "--crash-key and --crash-below are two failure rules"),
    ({"below_return": float("nan")}, "--crash-below must be a finite number"),
    ({"info_key": ""}, "--crash-key must be an info key"),
])
def test_bad_rules(kwargs, message) -> None:
    with pytest.raises(MixgailError, match=message):
        FailureRule.for_env(LAND_ID, **kwargs)


def test_the_cli_refuses_two_rules_and_a_reference_of_another_env(tmp_path, capsys) -> None:
    base = ["collect", "--env", "Pendulum-v1", "--policy", "scripted", "--pairs", "10", "--label", "negative",
            "--seed", "0"]
    assert main([*base, "--out", str(tmp_path / "a"), "--crash-key", "x", "--crash-below", "1"]) != 0
    assert "two failure rules" in capsys.readouterr().err
    assert main(["collect", "--env", "mixgail/RCCar-v0", "--policy", "scripted", "--pairs", "300", "--label",
                 "expert", "--seed", "0", "--out", str(tmp_path / "rc"), "--quiet"]) == 0
    assert main([*base, "--out", str(tmp_path / "b"), "--reference", str(tmp_path / "rc")]) != 0
    assert "holds mixgail/RCCar-v0 data, not Pendulum-v1" in capsys.readouterr().err
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()
