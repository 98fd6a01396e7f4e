"""mixgail/RCCar-v0: Gymnasium API, determinism, sensors, batched = single, autoreset, errors."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode

import mixgail  # noqa: F401  (registers the envs)
from mixgail.envs.rccar import RCCarEnv
from mixgail.envs.rccar_vector import RCCarVectorEnv
from mixgail.envs.scripted import make_scripted_driver

ENV_ID = "mixgail/RCCar-v0"


def random_actions(seed: int, steps: int, b: int, scale: float = 0.7) -> np.ndarray:
    return (np.random.default_rng(seed).uniform(-1, 1, (steps, b, 1)) * scale).astype(np.float32)


def test_check_env():
    check_env(RCCarEnv(), skip_render_check=True)
    check_env(gym.make(ENV_ID, render_mode="rgb_array").unwrapped)
    check_env(gym.make(ENV_ID, render_mode="rgb_array", track="oval").unwrapped)
    env = gym.make(ENV_ID)
    assert env.spec.max_episode_steps == 1000
    assert env.observation_space.shape == (20,) and env.action_space.shape == (1,)


def test_spaces_and_info():
    env = RCCarEnv()
    obs, info = env.reset(seed=0)
    assert obs.dtype == np.float32 and obs.shape == (20,)
    assert env.observation_space.contains(obs)
    assert set(info) == {"wall_index", "progress", "collision"}
    assert info == {"wall_index": 0, "progress": 0.0, "collision": False}
    obs, reward, terminated, truncated, info = env.step(np.array([0.0], dtype=np.float32))
    assert isinstance(reward, float) and reward > 0
    assert terminated is False and truncated is False
    assert isinstance(info["wall_index"], int) and 0 < info["progress"] < 0.01


def test_sensors_in_the_start_straight():
    # No start noise: the car sits on the centre line of the 1.5 m wide start straight,
    # facing along it. Rays at -90, 0, +90 degrees: both walls 0.75 m away (0.75 / 5 = 0.15),
    # nothing within 5 m ahead (the first corner's wall is ~9 m ahead).
    env = RCCarEnv(num_rays=3, fan_angle=np.pi, start_lateral_noise=0.0,
                   start_heading_noise=0.0)
    obs, _ = env.reset(seed=0)
    np.testing.assert_allclose(obs, [0.15, 1.0, 0.15], rtol=1e-6)
    # 19 rays over 180 degrees: symmetric about the heading on a straight.
    env = RCCarEnv(num_rays=19, start_lateral_noise=0.0, start_heading_noise=0.0)
    obs, _ = env.reset(seed=0)
    np.testing.assert_allclose(obs, obs[::-1], atol=1e-6)
    # Ray k at angle a_k from the heading reaches the side wall after 0.75 / |sin a_k|
    # (the rays up to 60 degrees either side of the axis reach 1.5 m or more: skip those).
    a = np.linspace(-np.pi / 2, np.pi / 2, 19)
    side = np.abs(a) >= np.deg2rad(60)
    np.testing.assert_allclose(obs[side], 0.75 / np.abs(np.sin(a[side])) / 5.0, rtol=1e-6)


def test_steering_angle_and_rate_limits():
    env = RCCarEnv(start_heading_noise=0.0, start_lateral_noise=0.0, max_steer=0.45,
                   max_steer_rate=4.0, dt=0.1)
    env.reset(seed=0)
    env.step(np.array([1.0]))
    assert env.sim.steer[0] == pytest.approx(0.4)  # rate limit: 4 rad/s * 0.1 s
    env.step(np.array([5.0]))  # finite values beyond +-1 are clipped
    assert env.sim.steer[0] == pytest.approx(0.45)
    env.step(np.array([-1.0]))
    assert env.sim.steer[0] == pytest.approx(0.05)


def test_determinism_same_seed_same_rollout():
    acts = random_actions(0, 300, 1)[:, 0]
    runs = []
    for _ in range(2):
        env = gym.make(ENV_ID)
        obs, _ = env.reset(seed=123)
        traj = [obs]
        for a in acts:
            obs, r, te, tr, info = env.step(a)
            traj.append(np.concatenate([obs, [r, te, tr, info["progress"]]]))
            if te or tr:
                obs, _ = env.reset()
                traj.append(obs)
        runs.append(np.concatenate(traj))
    np.testing.assert_array_equal(runs[0], runs[1])
    other = gym.make(ENV_ID).reset(seed=124)[0]
    assert not np.array_equal(other, runs[0][:20])


def _rollout_single(seed: int, actions: np.ndarray, max_steps: int) -> list[dict]:
    """A single env driven with `actions`, reset without a seed after each episode (what
    sub-env i of a batch does), recording each step like a same-step-autoreset batch."""
    env = gym.make(ENV_ID, max_episode_steps=max_steps)
    obs, _ = env.reset(seed=seed)
    out = [{"obs": obs}]
    for a in actions:
        nobs, r, te, tr, info = env.step(a)
        rec = {"final_obs": nobs, "r": r, "te": te, "tr": tr, "final_info": info}
        if te or tr:
            nobs, info = env.reset()
        rec["obs"], rec["info"] = nobs, info
        out.append(rec)
    return out


def test_batched_equals_single_with_autoreset():
    b, steps, limit = 6, 400, 150
    acts = random_actions(1, steps, b)
    venv = gym.make_vec(ENV_ID, num_envs=b, vectorization_mode="vector_entry_point",
                        max_episode_steps=limit)
    assert isinstance(venv.unwrapped, RCCarVectorEnv)
    assert venv.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    obs, info = venv.reset(seed=40)
    singles = [_rollout_single(40 + i, acts[:, i], limit) for i in range(b)]
    np.testing.assert_array_equal(obs, np.stack([s[0]["obs"] for s in singles]))
    n_ended = 0
    for t in range(steps):
        obs, r, te, tr, info = venv.step(acts[t])
        ref = [s[t + 1] for s in singles]
        np.testing.assert_array_equal(obs, np.stack([x["obs"] for x in ref]))
        np.testing.assert_array_equal(r, [x["r"] for x in ref])
        np.testing.assert_array_equal(te, [x["te"] for x in ref])
        np.testing.assert_array_equal(tr, [x["tr"] for x in ref])
        np.testing.assert_array_equal(info["final_obs"], np.stack([x["final_obs"] for x in ref]))
        for k in ("wall_index", "progress", "collision"):
            np.testing.assert_array_equal(info[k], [x["info"][k] for x in ref])
            np.testing.assert_array_equal(info["final_info"][k], [x["final_info"][k] for x in ref])
        np.testing.assert_array_equal(info["_final_obs"], te | tr)
        n_ended += int((te | tr).sum())
    assert n_ended > 10  # the comparison crossed many episode boundaries


NOISY = {"lidar_noise": 0.03, "steer_noise": 0.05, "steer_bias": 0.05}


@pytest.mark.parametrize("kwargs", [{}, NOISY], ids=["noise-free", "noisy"])
def test_native_batch_equals_gymnasium_sync_same_step(kwargs):
    b, steps = 4, 250
    acts = random_actions(2, steps, b)
    native = gym.make_vec(ENV_ID, num_envs=b, vectorization_mode="vector_entry_point", **kwargs)
    sync = gym.make_vec(ENV_ID, num_envs=b, vectorization_mode="sync",
                        vector_kwargs={"autoreset_mode": AutoresetMode.SAME_STEP}, **kwargs)
    o1, _ = native.reset(seed=9)
    o2, _ = sync.reset(seed=9)
    np.testing.assert_array_equal(o1, o2)
    for t in range(steps):
        o1, r1, te1, _, i1 = native.step(acts[t])
        o2, r2, te2, tr2, i2 = sync.step(acts[t])
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_array_equal(r1, r2)
        np.testing.assert_array_equal(te1, te2)
        ended = te2 | tr2
        if ended.any():
            np.testing.assert_array_equal(i1["final_obs"][ended],
                                          np.stack(list(i2["final_obs"][ended])))


def test_single_env_under_gymnasium_async_vector_env():
    b, steps = 2, 30
    acts = random_actions(3, steps, b)
    native = gym.make_vec(ENV_ID, num_envs=b, vectorization_mode="vector_entry_point")
    asyn = gym.make_vec(ENV_ID, num_envs=b, vectorization_mode="async",
                        vector_kwargs={"autoreset_mode": AutoresetMode.SAME_STEP})
    try:
        np.testing.assert_array_equal(native.reset(seed=3)[0], asyn.reset(seed=3)[0])
        for t in range(steps):
            o1, r1, *_ = native.step(acts[t])
            o2, r2, *_ = asyn.step(acts[t])
            np.testing.assert_array_equal(o1, o2)
            np.testing.assert_array_equal(r1, r2)
    finally:
        asyn.close()


def test_no_information_leaks_across_autoreset():
    venv = RCCarVectorEnv(3, max_episode_steps=25)
    obs, _ = venv.reset(seed=0)
    hard_left = np.array([[1.0], [0.0], [0.0]], dtype=np.float32)  # env 0 crashes early
    lengths = {i: [] for i in range(3)}
    since = np.zeros(3, dtype=int)
    prev_progress = np.zeros(3)
    for _ in range(80):
        before = obs
        obs, r, te, tr, info = venv.step(hard_left)
        since += 1
        for i in np.flatnonzero(te | tr):
            lengths[i].append(since[i])
            since[i] = 0
            # The returned obs starts the next episode: progress 0, no collision ...
            assert info["progress"][i] == 0.0 and not info["collision"][i]
            # ... while the reward and final_info still belong to the episode that ended.
            assert info["final_info"]["progress"][i] > 0.0
            assert r[i] == info["final_info"]["progress"][i] - prev_progress[i]
            assert not np.array_equal(info["final_obs"][i], obs[i])
            if te[i]:
                assert info["final_info"]["collision"][i]
        for i in np.flatnonzero(~(te | tr)):
            np.testing.assert_array_equal(info["final_obs"][i], obs[i])
        assert not np.shares_memory(obs, before)
        np.testing.assert_array_equal(r, info["final_info"]["progress"] - prev_progress)
        prev_progress = info["progress"]
    # Env 0 crashed each time after the same few steps (the step counter restarted at each
    # reset); envs 1 and 2 drove straight and were truncated after exactly 25 steps.
    assert len(lengths[0]) >= 3 and max(lengths[0]) < 25
    assert lengths[1] and all(n == 25 for n in lengths[1]) and lengths[1] == lengths[2]


def test_progress_reward_sums_to_one_on_a_complete_run():
    env = gym.make(ENV_ID)
    driver = make_scripted_driver(env)
    obs, info = env.reset(seed=3)
    total, walls = 0.0, [info["wall_index"]]
    for _ in range(1000):
        obs, r, te, tr, info = env.step(driver(obs))
        total += r
        walls.append(info["wall_index"])
        if te or tr:
            break
    assert te and not info["collision"] and info["progress"] == 1.0
    assert total == pytest.approx(1.0, abs=1e-9)
    assert walls[-1] == 44 and (np.diff(walls) >= 0).all()  # 45 m course, 1 m panels


def test_wall_contact_terminates_with_partial_progress():
    env = gym.make(ENV_ID)
    env.reset(seed=0)
    total = 0.0
    for _ in range(100):
        _, r, te, _, info = env.step(np.array([1.0], dtype=np.float32))
        total += r
        if te:
            break
    assert te and info["collision"]
    assert 0 < info["progress"] < 0.2
    assert total == pytest.approx(info["progress"])


def test_make_vec_time_limit_from_registration():
    venv = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="vector_entry_point")
    assert venv.unwrapped.max_episode_steps == 1000
    venv = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="vector_entry_point",
                        max_episode_steps=5)
    venv.reset(seed=0)
    for t in range(5):
        _, _, te, tr, info = venv.step(np.zeros((2, 1), dtype=np.float32))
    assert tr.all() and not te.any() and info["_final_obs"].all()


def test_vector_seeding_variants():
    venv = RCCarVectorEnv(3)
    a, _ = venv.reset(seed=[5, 6, 7])
    b, _ = venv.reset(seed=5)
    np.testing.assert_array_equal(a, b)
    venv.reset()  # no seed: the generators carry on
    with pytest.raises(ValueError, match="3 seeds"):
        venv.reset(seed=[1, 2])


@pytest.mark.parametrize("action", [np.array([np.nan]), np.array([np.inf]),
                                    np.array([0.1, 0.2]), np.zeros((1, 1)), "left"])
def test_bad_actions_raise(action):
    env = RCCarEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError):
        env.step(action)


def test_bad_batched_actions_raise():
    venv = RCCarVectorEnv(2)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        venv.step(np.zeros((2,), dtype=np.float32))
    with pytest.raises(ValueError, match="NaN"):
        venv.step(np.array([[0.0], [np.nan]], dtype=np.float32))


@pytest.mark.parametrize("kwargs,match", [
    ({"track": "monza"}, "known tracks: corridor, oval"),
    ({"speed": -1.0}, "speed"),
    ({"speed": float("nan")}, "speed"),
    ({"num_rays": 0}, "num_rays"),
    ({"fan_angle": 7.0}, "fan_angle"),
    ({"max_steer": 2.0}, "max_steer"),
    ({"speed": 10.0}, "pass through a wall"),
    ({"car_radius": 0.7}, "half width"),
    ({"start_heading_noise": -0.1}, "start_heading_noise"),
    ({"wheel_base": 0.3}, "unexpected keyword"),
    ({"render_mode": "human"}, "render_mode"),
])
def test_invalid_parameters_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        RCCarEnv(**kwargs)
    if "render_mode" not in kwargs:
        with pytest.raises(ValueError, match=match):
            RCCarVectorEnv(2, **kwargs)


def test_track_choice_and_track_objects():
    from mixgail.envs.tracks import make_track

    env = RCCarEnv(track="oval")
    assert env.track.scale == "rc" and env.track.closed
    tr = make_track("random", seed=4, scale="rc")
    env = RCCarEnv(track=tr)
    assert env.track is tr
    a = RCCarEnv(track="random", track_seed=4).track
    np.testing.assert_array_equal(a.centre, tr.centre)


def test_sensor_and_actuation_noise():
    """Noise is seeded per episode: same seed same noise, different seeds differ, and its
    size on the LiDAR matches lidar_noise (a car parked... driving the start straight)."""
    clean = gym.make(ENV_ID)
    noisy = gym.make(ENV_ID, lidar_noise=0.02)
    o_clean, _ = clean.reset(seed=5)
    o_noisy, _ = noisy.reset(seed=5)
    diffs = []
    for _ in range(20):
        diffs.append(o_noisy - o_clean)
        o_clean, *_ = clean.step(np.zeros(1, np.float32))
        o_noisy, *_ = noisy.step(np.zeros(1, np.float32))
    d = np.concatenate(diffs)[np.concatenate(diffs) != 0]  # unclipped entries
    assert 0.015 < d.std() < 0.025 and abs(d.mean()) < 0.005
    again = gym.make(ENV_ID, lidar_noise=0.02)
    np.testing.assert_array_equal(again.reset(seed=5)[0], noisy.reset(seed=5)[0])
    assert not np.array_equal(again.reset(seed=6)[0], noisy.reset(seed=5)[0])
    # Steering trim makes a straight command curve: the car drifts sideways.
    drift = gym.make(ENV_ID, steer_bias=0.2, start_lateral_noise=0.0, start_heading_noise=0.0)
    drift.reset(seed=1)
    for _ in range(10):
        _, _, _, _, info = drift.step(np.zeros(1, np.float32))
    sim = drift.unwrapped.sim
    assert abs(sim.steer_bias[0]) > 0 and abs(sim.yaw[0] - sim.track.heading_at(np.array([sim.s[0]]))[0]) > 0.01


def test_snapshot_restores_the_exact_state():
    env = gym.make_vec(ENV_ID, num_envs=3, vectorization_mode="vector_entry_point", **NOISY)
    env.reset(seed=0)
    acts = random_actions(7, 400, 3)
    for t in range(60):
        env.step(acts[t])
    snap = env.unwrapped.get_state()
    first = [env.step(acts[t]) for t in range(60, 400)]
    other = gym.make_vec(ENV_ID, num_envs=3, vectorization_mode="vector_entry_point", **NOISY)
    other.reset(seed=99)
    other.unwrapped.set_state(snap)
    for t, ref in zip(range(60, 400), first):
        got = other.step(acts[t])
        np.testing.assert_array_equal(got[0], ref[0])
        np.testing.assert_array_equal(got[1], ref[1])
    wrong = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="vector_entry_point")
    wrong.reset(seed=0)
    with pytest.raises(ValueError, match="snapshot"):
        wrong.unwrapped.set_state(snap)
