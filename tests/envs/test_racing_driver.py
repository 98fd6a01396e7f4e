"""The Racing-v0 scripted driver: it laps every built-in track; too fast, it crashes."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import mixgail  # noqa: F401  (registers the envs)
from mixgail.envs.racing import END_COLLISION, END_FINISHED
from mixgail.envs.racing_driver import (
    RacingScriptedDriver,
    speed_profile,
    track_curvature,
)
from mixgail.envs.scripted import make_scripted_driver
from mixgail.envs.tracks import TRACK_NAMES, make_track
from mixgail.errors import MixgailError

ID = "mixgail/Racing-v0"


def drive_batch(track: str, num_envs: int, seed: int = 0, max_steps: int = 2000, **driver_kw):
    """Run one episode per sub-env with the scripted driver; returns each episode's final
    info (dict of (B,) arrays) and the episode lengths."""
    venv = gym.make_vec(ID, num_envs=num_envs, vectorization_mode="vector_entry_point",
                        track=track, max_laps=1, max_episode_steps=max_steps)
    driver = make_scripted_driver(venv, seed=seed, **driver_kw)
    assert isinstance(driver, RacingScriptedDriver)
    obs, _ = venv.reset(seed=seed)
    done = np.zeros(num_envs, dtype=bool)
    final = {k: np.zeros(num_envs)
             for k in ("end", "lap", "collisions", "distance_raced", "progress")}
    length = np.zeros(num_envs, dtype=np.int64)
    for t in range(max_steps):
        obs, _, term, trunc, info = venv.step(driver(obs))
        new = (term | trunc) & ~done
        if new.any():
            for k, values in final.items():
                values[new] = info["final_info"][k][new]
        length[new] = t + 1
        done |= new
        if done.all():
            break
    return final, length


@pytest.mark.parametrize("track", TRACK_NAMES)
def test_scripted_driver_laps_every_track_without_touching_a_wall(track: str):
    final, length = drive_batch(track, num_envs=3)
    assert (final["end"] == END_FINISHED).all(), final
    assert (final["collisions"] == 0).all() and (final["lap"] == 1).all()
    assert (final["progress"] >= 1.0).all() and (final["progress"] < 1.01).all()
    assert (length < 2000).all()


def test_too_fast_into_the_corners_crashes():
    final, _ = drive_batch("technical", num_envs=2, speed_scale=1.4)
    assert (final["end"] == END_COLLISION).all()


def test_single_env_actions_and_bounds():
    env = gym.make(ID, track="oval")
    driver = make_scripted_driver(env, noise=0.3, seed=1)
    obs, _ = env.reset(seed=0)
    for _ in range(50):
        a = driver(obs)
        assert a.shape == (3,) and a.dtype == np.float32
        assert env.action_space.contains(a)
        obs, *_ = env.step(a)


def test_noise_is_seeded():
    def run(seed: int) -> np.ndarray:
        env = gym.make(ID)
        driver = RacingScriptedDriver(env, noise=0.1, seed=seed)
        obs, _ = env.reset(seed=0)
        acts = []
        for _ in range(30):
            acts.append(driver(obs))
            obs, *_ = env.step(acts[-1])
        return np.array(acts)

    np.testing.assert_array_equal(run(3), run(3))
    assert not np.array_equal(run(3), run(4))


def test_drives_a_sync_vector_env_of_single_envs():
    env = gym.make_vec(ID, num_envs=2, vectorization_mode="sync")
    driver = make_scripted_driver(env)
    obs, _ = env.reset(seed=0)
    for _ in range(200):
        obs, _, term, _, _ = env.step(driver(obs))
        assert not term.any()
    assert (obs[:, 21] * 300 > 100).all()  # both cars got going


def test_speed_profile_brakes_before_corners():
    track = make_track("oval", scale="racing")
    car = gym.make(ID).unwrapped.sim.car
    kappa = np.abs(track_curvature(track))
    v = speed_profile(track, car)
    # On the bends (radius ~169 m) the cornering limit at 70% grip with downforce ...
    bend = kappa > 0.9 * kappa.max()
    mu = 0.7 * car.mu
    limit = np.sqrt(mu * 9.81 / (kappa[bend] - mu * car.downforce / car.mass))
    assert (v[bend] <= limit * (1 + 1e-9)).all()
    assert np.median(v[bend] / limit) == pytest.approx(1.0)
    # ... and never faster than braking at 8 m/s^2 allows from one point to the next.
    ds = np.diff(np.append(track.s, track.length))
    nxt = np.roll(v, -1)
    assert (v**2 <= nxt**2 + 2 * 8.0 * ds + 1e-6).all()
    assert v.max() > 1.5 * v.min()  # faster on the straights


@pytest.mark.parametrize("kwargs", [{"noise": -0.1}, {"speed_scale": 0.0},
                                    {"speed_scale": float("nan")}])
def test_invalid_driver_arguments(kwargs):
    with pytest.raises(MixgailError):
        make_scripted_driver(gym.make(ID), **kwargs)


def test_rejects_other_envs_and_wrong_batch():
    with pytest.raises(MixgailError):
        RacingScriptedDriver(gym.make("mixgail/RCCar-v0"))
    venv = gym.make_vec(ID, num_envs=2, vectorization_mode="vector_entry_point")
    driver = RacingScriptedDriver(venv)
    obs, _ = venv.reset(seed=0)
    with pytest.raises(ValueError):
        driver(obs[:1])
