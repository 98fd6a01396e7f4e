"""The pure-pursuit scripted driver: the steering law, completion, noise, dispatch, errors."""

from __future__ import annotations


import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import mixgail  # noqa: F401  (registers the envs)
from mixgail.envs.pursuit import pure_pursuit_steering
from mixgail.envs.scripted import make_scripted_driver
from mixgail.envs.track import build_track
from mixgail.errors import MixgailError

ENV_ID = "mixgail/RCCar-v0"


def straight_track():
    pts = np.stack([np.linspace(0, 50, 501), np.zeros(501)], axis=1)
    return build_track("straight", pts, 1.0, closed=False, ds=0.1, panel_length=1.0)


def test_pure_pursuit_steering_law():
    tr = straight_track()
    wb, ld = 0.26, 0.8
    # On the centre line, facing along it: no steering.
    xy = np.array([[10.0, 0.0], [20.0, -0.3], [30.0, 0.3]])
    delta = pure_pursuit_steering(tr, xy, np.zeros(3), None, ld, wb, max_steer=1.0)
    assert delta[0] == pytest.approx(0.0, abs=1e-12)
    # 0.3 m right of the line: the target (x + ld, 0) seen from the rear axle
    # (x - wb/2, -0.3) is at dx = ld + wb/2, dy = 0.3; the arc through it has curvature
    # 2 dy / (dx^2 + dy^2), and the bicycle steers atan(wb * curvature) (left, > 0).
    dx, dy = ld + wb / 2, 0.3
    expected = np.arctan(wb * 2 * dy / (dx**2 + dy**2))
    assert delta[1] == pytest.approx(expected, rel=1e-12)
    assert delta[2] == pytest.approx(-expected, rel=1e-12)  # mirror image
    # Facing backwards, the target is behind: full lock, clipped at max_steer.
    clipped = pure_pursuit_steering(tr, xy[1:2], np.array([np.pi - 0.1]), None, ld, wb, 0.45)
    assert abs(clipped[0]) == pytest.approx(0.45)
    # Per-env look-ahead and a hint give the same answer as the scalar version.
    per_env = pure_pursuit_steering(tr, xy, np.zeros(3), np.array([100, 200, 300]),
                                    np.full(3, ld), wb, 1.0)
    np.testing.assert_allclose(per_env, delta, atol=1e-12)


@pytest.mark.parametrize("track", ["corridor", "oval", "technical"])
def test_batched_driver_completes_without_collision(track: str):
    b = 16
    venv = gym.make_vec(ENV_ID, num_envs=b, vectorization_mode="vector_entry_point", track=track)
    driver = make_scripted_driver(venv)
    obs, _ = venv.reset(seed=100)
    done = np.zeros(b, dtype=bool)
    success = np.zeros(b, dtype=bool)
    for _ in range(1000):
        actions = driver(obs)
        assert actions.shape == (b, 1) and actions.dtype == np.float32
        obs, _, te, tr, info = venv.step(actions)
        ended = (te | tr) & ~done
        fin = info["final_info"]
        success[ended] = ~fin["collision"][ended] & (fin["progress"][ended] == 1.0)
        done |= ended
        if done.all():
            break
    assert success.all()


def test_single_env_and_sync_vector_env():
    env = gym.make(ENV_ID)
    driver = make_scripted_driver(env)
    obs, _ = env.reset(seed=0)
    assert driver(obs).shape == (1,)  # a (D,) observation gives a (A,) action
    assert driver(obs[None]).shape == (1, 1)
    sync = gym.make_vec(ENV_ID, num_envs=3, vectorization_mode="sync",
                        vector_kwargs={"autoreset_mode": AutoresetMode.SAME_STEP})
    native = gym.make_vec(ENV_ID, num_envs=3, vectorization_mode="vector_entry_point")
    d_sync, d_native = make_scripted_driver(sync), make_scripted_driver(native)
    o1, _ = sync.reset(seed=4)
    o2, _ = native.reset(seed=4)
    for _ in range(50):
        a1, a2 = d_sync(o1), d_native(o2)
        np.testing.assert_array_equal(a1, a2)
        o1, *_ = sync.step(a1)
        o2, *_ = native.step(a2)
    with pytest.raises(ValueError, match="rows"):
        d_native(o2[:2])


def test_noise_is_seeded_and_makes_crashes():
    b = 32
    venv = gym.make_vec(ENV_ID, num_envs=b, vectorization_mode="vector_entry_point")
    clean = make_scripted_driver(venv)
    obs, _ = venv.reset(seed=0)
    a = make_scripted_driver(venv, noise=0.5, seed=3)(obs)
    np.testing.assert_array_equal(a, make_scripted_driver(venv, noise=0.5, seed=3)(obs))
    assert np.abs(a).max() <= 1.0 and not np.array_equal(a, clean(obs))
    sloppy = make_scripted_driver(venv, noise=1.0, seed=0)
    crashed = np.zeros(b, dtype=bool)
    done = np.zeros(b, dtype=bool)
    for _ in range(1000):
        obs, _, te, tr, info = venv.step(sloppy(obs))
        ended = (te | tr) & ~done
        crashed |= ended & info["final_info"]["collision"]
        done |= ended
        if done.all():
            break
    assert 0 < crashed.sum()  # negative demonstrations: drives that end in a wall


def test_errors():
    env = gym.make(ENV_ID)
    with pytest.raises(MixgailError, match="constant speed"):
        make_scripted_driver(env, speed_scale=1.5)
    with pytest.raises(MixgailError, match="noise"):
        make_scripted_driver(env, noise=-1.0)
    with pytest.raises(MixgailError, match="no scripted driver"):
        make_scripted_driver(gym.make("Pendulum-v1"))


def test_dispatches_to_the_racing_driver():
    from mixgail.envs.racing_driver import RacingScriptedDriver

    driver = make_scripted_driver(gym.make("mixgail/Racing-v0"), noise=0.1, speed_scale=1.2)
    assert isinstance(driver, RacingScriptedDriver)
