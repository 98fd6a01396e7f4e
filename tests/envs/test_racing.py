"""mixgail/Racing-v0: API, sensors, reward, episode ends, batched == single, bad input."""

from __future__ import annotations

import copy
import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import mixgail  # noqa: F401  (registers the envs)
from mixgail.envs import car_dynamics as cd
from mixgail.envs.racing import (
    END_BACKWARDS,
    END_COLLISION,
    END_STALL,
    OBS_DIM,
    RacingEnv,
    RacingSim,
    progress_reward,
)
from mixgail.envs.racing_vector import RacingVectorEnv
from mixgail.envs.track import build_track
from mixgail.errors import MixgailError

ID = "mixgail/Racing-v0"


def straight_track(length: float = 1000.0, half_width: float = 6.0):
    """An open straight along +x from (0, 0): walls at y = +-half_width, a wall across x = 0."""
    centre = np.stack([np.linspace(0.0, length, 11), np.zeros(11)], axis=1)
    return build_track("straight", centre, half_width, closed=False, ds=2.0, panel_length=50.0,
                       start_s=10.0)


def random_actions(rng: np.random.Generator, n: int, b: int | None = None) -> np.ndarray:
    shape = (n, 3) if b is None else (n, b, 3)
    a = rng.uniform(size=shape)
    a[..., 0] = rng.uniform(-0.3, 0.3, size=shape[:-1])
    a[..., 2] *= 0.2
    return a.astype(np.float32)


# ----------------------------------------------------------------------------- API
def test_check_env_passes():
    env = gym.make(ID, render_mode="rgb_array")
    check_env(env.unwrapped)
    assert env.spec.max_episode_steps == 2000


def test_spaces_and_reset_observation():
    env = gym.make(ID)
    obs, info = env.reset(seed=3)
    assert env.observation_space.shape == (OBS_DIM,) and obs.dtype == np.float32
    assert env.action_space.shape == (3,)
    np.testing.assert_array_equal(env.action_space.low, [-1, 0, 0])
    assert env.observation_space.contains(obs)
    # At rest at idle on the start line.
    assert obs[21] == obs[22] == obs[23] == 0.0 and (obs[24:28] == 0).all()
    assert obs[28] == pytest.approx(0.1)
    assert info["distance_raced"] == 0.0 and info["lap"] == 0 and info["collisions"] == 0
    assert info["gear"] == 1


# ------------------------------------------------------------------------- sensors
def test_sensors_in_a_straight_corridor_match_hand_computed_geometry():
    env = RacingEnv(track=straight_track())
    env.reset(seed=0)
    # Car 1 m left of the centre line, pointing along +x, at 72 km/h.
    env.sim.set_pose(np.zeros(1, dtype=np.int64), 100.0, 1.0, 0.0, speed_kmh=72.0)
    obs = env.sim.obs[0]
    ranges = obs[1:20] * 200.0
    # Sensor k looks (-90 + 10 k) degrees clockwise from the nose: 0 is the left, 18 the right.
    assert ranges[0] == pytest.approx(5.0, abs=1e-4)  # left wall at y = 6
    assert ranges[18] == pytest.approx(7.0, abs=1e-4)  # right wall at y = -6
    assert ranges[6] == pytest.approx(5.0 / math.sin(math.radians(30)), abs=1e-4)
    assert ranges[15] == pytest.approx(7.0 / math.sin(math.radians(60)), abs=1e-4)
    assert ranges[9] == pytest.approx(200.0)  # the finish is open: nothing within range
    assert obs[0] == pytest.approx(0.0, abs=1e-7)  # aligned with the track axis
    assert obs[20] == pytest.approx(1.0 / 6.0)  # trackPos: + left (TORCS)
    assert obs[21] == pytest.approx(72.0 / 300.0) and obs[22] == 0.0 and obs[23] == 0.0
    # Wheels roll with the ground: 20 m/s over the radius, / 100.
    np.testing.assert_allclose(obs[24:28], 20.0 / cd.CarParams().wheel_radius / 100.0, rtol=1e-5)


def test_angle_sign_follows_torcs():
    env = RacingEnv(track=straight_track())
    env.reset(seed=0)
    # Nose turned 10 degrees to the right: the track axis is 10 degrees left of the car.
    env.sim.set_pose(np.zeros(1, dtype=np.int64), 100.0, 0.0, -math.radians(10.0))
    assert env.sim.obs[0, 0] == pytest.approx(10.0 / 180.0, abs=1e-6)
    env.sim.set_pose(np.zeros(1, dtype=np.int64), 100.0, -3.0, 0.0)
    assert env.sim.obs[0, 20] == pytest.approx(-0.5)  # right of the centre line


# -------------------------------------------------------------------------- reward
def test_progress_reward_hand_computed():
    # speed 100 km/h, angle 0.1 rad, trackPos -0.2:
    # 100 cos(0.1) - |100 sin(0.1)| - 100 * 0.2 = 99.5004 - 9.9833 - 20 = 69.5171
    r = progress_reward(np.array([100.0, 100.0, -50.0]), np.array([0.1, -0.1, 0.0]),
                        np.array([-0.2, 0.2, 0.5]))
    np.testing.assert_allclose(r, [69.51709, 69.51709, -50.0 + 25.0], atol=1e-4)


def test_step_reward_is_the_torcs_progress_of_the_new_state():
    env = gym.make(ID)
    obs, _ = env.reset(seed=1)
    rng = np.random.default_rng(1)
    for a in random_actions(rng, 60):
        obs, reward, term, trunc, _ = env.step(a)
        sim = env.unwrapped.sim
        expected = progress_reward(sim.state[:, cd.VX] * 3.6, obs[None, 0] * np.pi, obs[None, 20])
        assert reward == pytest.approx(float(expected[0]), rel=1e-5, abs=1e-3)
        assert reward == pytest.approx(
            float(progress_reward(obs[21] * 300, obs[0] * np.pi, obs[20])), rel=1e-4, abs=1e-2)
        if term or trunc:
            break


def test_straight_run_earns_speed_per_step_and_distance():
    env = RacingEnv(track=straight_track(), start_lateral_noise=0.0, start_heading_noise=0.0)
    env.reset(seed=0)
    total = 0.0
    for _ in range(100):
        _, r, term, _, info = env.step(np.array([0.0, 1.0, 0.0]))
        total += r
        assert r == pytest.approx(info["speed_kmh"], rel=1e-6)  # on the axis, pointing along it
    assert not term
    assert total > 100 * 50.0
    assert info["distance_raced"] == pytest.approx(env.sim.state[0, cd.X] - 10.0)
    assert info["speed_kmh"] > 100.0


# --------------------------------------------------------------------- episode end
def test_hitting_the_wall_terminates_and_counts_a_collision():
    env = gym.make(ID)
    env.reset(seed=0)
    for t in range(400):
        _, _, term, trunc, info = env.step(np.array([1.0, 1.0, 0.0]))
        if term:
            break
    assert term and not trunc and info["collision"] and info["collisions"] == 1
    assert info["end"] == END_COLLISION


@pytest.mark.parametrize("margin, hit", [(-0.02, False), (0.02, True)])
def test_wall_contact_uses_the_body_footprint(margin: float, hit: bool):
    env = RacingEnv(track=straight_track())
    env.reset(seed=0)
    car = env.sim.car
    yaw = math.radians(10.0)
    # The 4.5 m x 1.9 m body turned by 10 degrees reaches this far across the track:
    reach = 0.5 * car.length * math.sin(yaw) + 0.5 * car.width * math.cos(yaw)  # 1.326 m
    env.sim.set_pose(np.zeros(1, dtype=np.int64), 100.0, 6.0 - reach + margin, yaw)
    _, _, term, _, info = env.step(np.zeros(3))  # at rest: the car does not move
    assert term is hit and info["collision"] is hit


def test_reversing_into_the_start_wall_of_an_open_track():
    env = RacingEnv(track=straight_track())
    env.reset(seed=0)
    env.sim.set_pose(np.zeros(1, dtype=np.int64), 2.0, 0.0, 0.0)  # the tail past x = 0
    _, _, term, _, info = env.step(np.zeros(3))
    assert term and info["collision"]


def test_stalling_terminates():
    env = gym.make(ID, stall_steps=30)
    env.reset(seed=0)
    for t in range(30):
        _, _, term, _, info = env.step(np.zeros(3))
    assert term and info["end"] == END_STALL and t == 29


def test_driving_backwards_terminates():
    env = RacingEnv(track="oval", backward_steps=10)
    env.reset(seed=0)
    x, y, yaw = env.sim.poses[0]
    env.sim.set_pose(np.zeros(1, dtype=np.int64), x + 50.0, y, yaw + math.pi, speed_kmh=30.0)
    for t in range(10):
        _, _, term, _, info = env.step(np.array([0.0, 0.3, 0.0]))
    assert term and info["end"] == END_BACKWARDS


def test_time_limit_truncates():
    env = gym.make(ID, max_episode_steps=7)
    env.reset(seed=0)
    for _ in range(7):
        _, _, term, trunc, _ = env.step(np.array([0.0, 0.5, 0.0]))
    assert trunc and not term
    env = RacingEnv(max_episode_steps=5)
    env.reset(seed=0)
    out = [env.step(np.array([0.0, 0.5, 0.0]))[3] for _ in range(5)]
    assert out == [False] * 4 + [True]


def test_out_of_range_actions_are_clipped_not_rejected():
    a, b = gym.make(ID), gym.make(ID)
    a.reset(seed=0)
    b.reset(seed=0)
    for _ in range(20):
        oa = a.step(np.array([5.0, 2.0, -1.0]))[0]
        ob = b.step(np.array([1.0, 1.0, 0.0]))[0]
    np.testing.assert_array_equal(oa, ob)


# --------------------------------------------------------------- determinism, batch
def test_same_seed_same_rollout():
    rng = np.random.default_rng(5)
    acts = random_actions(rng, 150)
    runs = []
    for _ in range(2):
        env = gym.make(ID, track="technical")
        obs, _ = env.reset(seed=42)
        traj = [obs]
        for a in acts:
            obs, r, term, trunc, _ = env.step(a)
            traj.append(np.append(obs, r))
            if term or trunc:
                break
        runs.append(np.concatenate(traj))
    np.testing.assert_array_equal(runs[0], runs[1])
    env = gym.make(ID, track="technical")
    assert not np.array_equal(env.reset(seed=43)[0], runs[0][:OBS_DIM])


def test_make_vec_returns_the_native_batch():
    venv = gym.make_vec(ID, num_envs=3, vectorization_mode="vector_entry_point")
    assert isinstance(venv, RacingVectorEnv)
    assert venv.max_episode_steps == 2000
    assert venv.metadata["autoreset_mode"] == gym.vector.AutoresetMode.SAME_STEP
    obs, info = venv.reset(seed=0)
    assert obs.shape == (3, OBS_DIM) and info["distance_raced"].shape == (3,)
    assert info["_lap"].all()


def test_batched_equals_single_across_autoresets():
    b, n, limit = 4, 260, 90  # the time limit forces resets; random actions crash some cars
    rng = np.random.default_rng(7)
    acts = random_actions(rng, n, b)
    venv = gym.make_vec(ID, num_envs=b, vectorization_mode="vector_entry_point",
                        max_episode_steps=limit, track="random", track_seed=3)
    obs, _ = venv.reset(seed=100)
    out = [venv.step(acts[t]) for t in range(n)]
    ends = 0
    for i in range(b):
        env = gym.make(ID, max_episode_steps=limit, track="random", track_seed=3)
        o, _ = env.reset(seed=100 + i)
        np.testing.assert_array_equal(o, obs[i])
        for t in range(n):
            o, r, term, trunc, inf = env.step(acts[t, i])
            vo, vr, vterm, vtrunc, vinfo = out[t]
            np.testing.assert_array_equal(o, vinfo["final_obs"][i])
            assert (r, term, trunc) == (vr[i], vterm[i], vtrunc[i])
            if term or trunc:
                ends += 1
                assert vinfo["_final_obs"][i]
                assert vinfo["final_info"]["distance_raced"][i] == inf["distance_raced"]
                o, _ = env.reset()
            np.testing.assert_array_equal(o, vo[i])
    assert ends >= b  # every car ended at least one episode


def test_no_leak_across_autoreset():
    venv = RacingVectorEnv(2, max_episode_steps=40)
    venv.reset(seed=9)
    # Car 0 drives on; car 1 steers into the wall at full throttle.
    a = np.array([[0.0, 0.8, 0.0], [1.0, 1.0, 0.0]], dtype=np.float32)
    for _ in range(40):
        rng_before = copy.deepcopy(venv.np_random_generators[1])
        obs, _, term, trunc, info = venv.step(a)
        if term[1] or trunc[1]:
            break
    assert term[1] and info["final_info"]["collision"][1]
    # The returned observation is a start-line one: at rest, nothing carried over ...
    assert (obs[1, 21:28] == 0).all() and obs[1, 28] == pytest.approx(0.1)
    assert info["distance_raced"][1] == 0.0 and info["collisions"][1] == 0
    assert info["lap"][1] == 0 and info["gear"][1] == 1 and venv.sim.elapsed[1] == 0
    # ... while final_obs is where the episode ended.
    assert info["final_obs"][1, 21] > 0.0 and info["final_info"]["collisions"][1] == 1
    # The new episode is exactly a fresh env's episode from the same generator state.
    fresh = RacingSim(1, venv.config)
    fresh.reset_envs(np.zeros(1, dtype=np.int64), [rng_before])
    np.testing.assert_array_equal(fresh.obs[0], obs[1])
    np.testing.assert_array_equal(fresh.state[0], venv.sim.state[1])
    for _ in range(30):
        obs, *_ = venv.step(np.array([[0.0, 0.5, 0.0], [0.1, 0.9, 0.0]]))
        fresh.step(np.array([[0.1, 0.9, 0.0]]))
        np.testing.assert_array_equal(fresh.obs[0], obs[1])


def test_seed_list_and_unseeded_resets():
    venv = RacingVectorEnv(2)
    obs, _ = venv.reset(seed=[5, 6])
    single = RacingEnv()
    np.testing.assert_array_equal(obs[1], single.reset(seed=6)[0])
    with pytest.raises(ValueError):
        venv.reset(seed=[1, 2, 3])


def test_single_env_works_under_sync_vector_env():
    env = gym.make_vec(ID, num_envs=2, vectorization_mode="sync")
    obs, _ = env.reset(seed=0)
    assert obs.shape == (2, OBS_DIM)
    obs, r, _, _, _ = env.step(np.tile([0.0, 0.5, 0.0], (2, 1)).astype(np.float32))
    assert r.shape == (2,) and np.isfinite(obs).all()


# ------------------------------------------------------------------------- render
@pytest.mark.parametrize("view", ["track", "follow"])
def test_render_shows_the_car(view: str):
    env = gym.make(ID, render_mode="rgb_array", render_size=(200, 240), render_view=view)
    env.reset(seed=0)
    for _ in range(5):
        env.step(np.array([0.0, 1.0, 0.0]))
    img = env.render()
    assert img.shape == (200, 240, 3) and img.dtype == np.uint8
    red = (img[..., 0] > 180) & (img[..., 1] < 80) & (img[..., 2] < 80)
    assert red.sum() >= 4


def test_vector_render_and_no_render_mode():
    venv = RacingVectorEnv(3, render_mode="rgb_array", render_size=(120, 120))
    venv.reset(seed=0)
    venv.step(np.tile([0.0, 1.0, 0.0], (3, 1)))
    assert venv.render().shape == (120, 120, 3)
    with pytest.warns(UserWarning, match="render_mode"):
        assert RacingEnv().render() is None


# ----------------------------------------------------------------------- bad input
@pytest.mark.parametrize("action", [
    np.zeros(2), np.zeros((1, 3)), np.array([np.nan, 0.0, 0.0]), np.array([0.0, np.inf, 0.0]),
    np.array([0.0, 0.0, -np.inf]), "fast",
])
def test_bad_actions_raise(action):
    env = gym.make(ID)
    env.reset(seed=0)
    with pytest.raises(ValueError):
        env.step(action)


def test_bad_batched_actions_raise():
    venv = RacingVectorEnv(2)
    venv.reset(seed=0)
    with pytest.raises(ValueError):
        venv.step(np.zeros((3, 3)))
    a = np.zeros((2, 3))
    a[1, 1] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        venv.step(a)


def test_unknown_track_lists_the_known_ones():
    with pytest.raises(ValueError, match="oval"):
        gym.make(ID, track="monza")


@pytest.mark.parametrize("kwargs", [
    {"dt": 0.0}, {"dt": float("nan")}, {"substeps": 0}, {"dt": 0.2, "substeps": 5},
    {"stall_steps": -1}, {"start_speed": -5.0}, {"max_laps": 0}, {"car": "fast"},
    {"backward_distance": 0.0}, {"start_lateral_noise": 5.5}, {"track_seed": 1.5},
    {"render_mode": "human"}, {"render_view": "side"}, {"no_such_option": 1},
    {"max_episode_steps": 0},
])
def test_invalid_parameters_raise(kwargs):
    with pytest.raises(MixgailError):
        RacingEnv(**kwargs)


def test_snapshot_restores_the_exact_state():
    import gymnasium as gym

    env = gym.make_vec("mixgail/Racing-v0", num_envs=3, vectorization_mode="vector_entry_point")
    env.reset(seed=0)
    rng = np.random.default_rng(3)
    acts = np.stack([rng.uniform([-1, 0, 0], [1, 1, 1], size=(3, 3)) for _ in range(300)]).astype(np.float32)
    for t in range(100):
        env.step(acts[t])
    snap = env.unwrapped.get_state()
    first = [env.step(acts[t]) for t in range(100, 300)]
    other = gym.make_vec("mixgail/Racing-v0", num_envs=3, vectorization_mode="vector_entry_point")
    other.reset(seed=42)
    other.unwrapped.set_state(snap)
    for t, ref in zip(range(100, 300), first):
        got = other.step(acts[t])
        np.testing.assert_array_equal(got[0], ref[0])
        np.testing.assert_array_equal(got[1], ref[1])
