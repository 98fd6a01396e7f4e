"""Small Pendulum-v1 datasets for trainer tests: a swing-up controller (expert) and random
torques (negative), collected through the library's own collection path."""

from __future__ import annotations

import numpy as np
import pytest

import dataclasses

from mixgail.data.collect import DemoSource, collect_demonstrations
from mixgail.data.demonstrations import Demonstrations
from mixgail.envs.make import make_vec_env
from mixgail.evaluation import eval_protocol, reference_from_driver

PENDULUM = "Pendulum-v1"


def swing_up(obs: np.ndarray) -> np.ndarray:
    """Energy pumping far from upright, PD control near it (theta'' = 15 sin(theta) + 3u)."""
    cos, sin, omega = obs[:, 0], obs[:, 1], obs[:, 2]
    theta = np.arctan2(sin, cos)
    energy = 0.5 * omega**2 + 15.0 * (cos - 1.0)  # 0 at upright rest; dE/dt = 3 u omega
    pump = 2.0 * np.sign(omega + 1e-6) * np.where(energy < 0, 1.0, -1.0)
    pd = -10.0 * theta - 2.0 * omega
    u = np.where(cos > 0.9, pd, pump)
    return np.clip(u, -2.0, 2.0)[:, None].astype(np.float32)


def _collect(driver, label: str, pairs: int, seed: int) -> Demonstrations:
    env = make_vec_env(PENDULUM, 4)
    try:
        return collect_demonstrations(
            env, DemoSource(name=f"test-{label}", driver=driver), pairs, label, seed=seed, env_id=PENDULUM
        )
    finally:
        env.close()


def pendulum_expert_demos(pairs: int) -> Demonstrations:
    """``pairs`` swing-up pairs with the score reference an expert dataset gets when it is made
    (mixgail collect does this)."""
    demos = _collect(swing_up, "expert", pairs, seed=0)
    reference = reference_from_driver(PENDULUM, lambda env: swing_up, "test-expert", eval_protocol(PENDULUM).seeds)
    return dataclasses.replace(demos, score_reference=reference)


def pendulum_random_demos(pairs: int) -> Demonstrations:
    """``pairs`` negative pairs of uniformly random torques."""
    rng = np.random.default_rng(0)
    return _collect(lambda obs: rng.uniform(-2, 2, size=(len(obs), 1)).astype(np.float32), "negative", pairs, seed=1)


@pytest.fixture(scope="session")
def pendulum_expert() -> Demonstrations:
    return pendulum_expert_demos(1600)


@pytest.fixture(scope="session")
def pendulum_negative() -> Demonstrations:
    return pendulum_random_demos(800)


@pytest.fixture(scope="session")
def pendulum_table1_demos() -> tuple[Demonstrations, Demonstrations]:
    """Table I's Pendulum-v1 sizes (4,510 expert pairs; 2,255 negative), for the learning tests."""
    return pendulum_expert_demos(4510), pendulum_random_demos(2255)
