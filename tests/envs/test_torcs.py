"""mixgail/Torcs-v0: the real TORCS through the bridge robot.

Tests that need TORCS skip (with the reason) where it is not installed or the robot is not
built (`mixgail torcs install`); the rest (config validation, messages, protocol) always run.
Each TORCS launch costs tens of milliseconds, so the file stays well under 30 s; the check of
the range finders on every installed track is behind ``-m slow``.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import tempfile
import textwrap
import time

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import mixgail  # noqa: F401  (registers the envs)
from mixgail.envs.torcs import protocol as P
from mixgail.envs.torcs.config import TorcsConfig
from mixgail.envs.torcs.install import unavailable_reason
from mixgail.errors import MixgailError

ID = "mixgail/Torcs-v0"


_REASON = unavailable_reason()
needs_torcs = pytest.mark.skipif(_REASON is not None, reason=f"TORCS unavailable: {_REASON}")


def _env(**kw):
    from mixgail.envs.torcs.env import TorcsEnv

    return TorcsEnv(**kw)


def _drive(env, actions, seed):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for a in actions:
        obs, r, te, tr, info = env.step(a)
        out.append(obs)
        if te or tr:
            break
    return np.array(out)


# ------------------------------------------------------------------ always run
def test_config_rejects_bad_values():
    with pytest.raises(MixgailError, match="skill_level"):
        TorcsConfig(skill_level="expert")
    with pytest.raises(MixgailError, match="start_lateral_noise"):
        TorcsConfig(start_lateral_noise=-1.0)
    with pytest.raises(MixgailError, match="max_laps"):
        TorcsConfig(max_laps=0)
    with pytest.raises(MixgailError, match="fuel"):
        TorcsConfig(fuel=float("nan"))


def test_an_unknown_option_is_named_with_the_ones_each_env_takes():
    from mixgail.envs.torcs.vector import TorcsVectorEnv

    # Checked before TORCS is looked for, so the message is the same without it installed.
    with pytest.raises(MixgailError, match=r"unknown option\(s\) 'trak'; it takes render_mode, .*\bplacement, track, car"):
        gym.make("mixgail/Torcs-v0", trak="g-track-1")
    # The single env's placement options are not the vector env's: it names its own (cpus, pin).
    with pytest.raises(MixgailError, match=r"unknown option\(s\) 'cpu', 'placement'; it takes num_envs, .*\bpin, cpus\b") as exc:
        TorcsVectorEnv(num_envs=2, cpu=1, placement=False)
    assert "\n" not in str(exc.value)


def test_missing_torcs_names_the_apt_packages(monkeypatch):
    from mixgail.envs.torcs import install

    monkeypatch.setattr(install, "find_system_torcs", lambda: (None, None))
    with pytest.raises(MixgailError) as exc:
        install.find_torcs()
    msg = str(exc.value)
    assert "apt-get install -y torcs torcs-data" in msg and "\n" not in msg


def test_unknown_track_and_car_list_installed():
    cfg = TorcsConfig(track="no-such-track")
    with pytest.raises(MixgailError, match="installed tracks: a-track, b-track"):
        cfg.check_installed({"b-track": "road", "a-track": "oval"}, ["car1"])
    with pytest.raises(MixgailError, match="installed cars: car1"):
        TorcsConfig(track="a-track", car="nope").check_installed({"a-track": "oval"}, ["car1"])


def test_hello_parsing_and_version_guard():
    v = P.PROTOCOL_VERSION
    text = (f"mixgail-bridge {v}\ntrack t\nlength 100.5\nwidth 12\nnseg 3\nobs 29\n"
            "raw x y reward\nend\n").encode()
    h = P.parse_hello(text)
    assert h.track == "t" and h.length == 100.5 and h.raw_names == ("x", "y", "reward")
    assert h.reply_size == P.RAW_OFFSET + 3 * 8
    with pytest.raises(ValueError, match=f"protocol {v + 1}"):
        P.parse_hello(text.replace(f"bridge {v}".encode(), f"bridge {v + 1}".encode()))


def test_command_layout():
    m = P.pack_reset(12.5, -1.0, 0.1, 3.0)
    assert len(m) == 64 and P.COMMAND.unpack(m)[0] == P.OP_RESET
    assert P.COMMAND.unpack(m)[5:9] == (12.5, -1.0, 0.1, 3.0)


def test_doctor_reports_fixes(monkeypatch):
    from mixgail.envs.torcs import doctor, install

    monkeypatch.setattr(install, "find_system_torcs", lambda: (None, None))
    checks = {c.name: c for c in doctor.doctor(launch=False)}
    assert not checks["torcs"].ok and checks["torcs"].fix == "apt-get install -y torcs"
    assert checks["torcs-data"].fix == "apt-get install -y torcs-data"


# ------------------------------------------------------------------ with TORCS
@needs_torcs
def test_check_env_and_spaces():
    env = gym.make(ID)
    try:
        check_env(env.unwrapped, skip_render_check=True)
        obs, info = env.reset(seed=0)
        assert obs.shape == (29,) and obs.dtype == np.float32
        assert env.observation_space.contains(obs)
        assert env.spec.max_episode_steps == 5000
    finally:
        env.close()


@needs_torcs
def test_unknown_track_message_lists_installed():
    with pytest.raises(MixgailError, match="installed tracks: .*g-track-1"):
        gym.make(ID, track="no-such-track")


@needs_torcs
def test_same_seed_same_trajectory():
    rng = np.random.default_rng(0)
    actions = np.column_stack([rng.uniform(-0.2, 0.2, 150), np.full(150, 0.6), np.zeros(150)])
    env = _env()
    try:
        a = _drive(env, actions, seed=3)
        b = _drive(env, actions, seed=3)
        c = _drive(env, actions, seed=4)
    finally:
        env.close()
    assert a.shape == b.shape and np.array_equal(a, b)
    assert not np.array_equal(a[0], c[0])  # another seed, another start


@needs_torcs
def test_observation_scaling_and_reward():
    env = _env(start_lateral=1.5, start_lateral_noise=0.0, start_heading_noise=0.0)
    try:
        obs, info = env.reset(seed=0)
        assert info["to_middle"] == pytest.approx(1.5, abs=0.05)
        for _ in range(250):  # the SCR "simple driver": steer along the track, to the middle
            steer = (obs[0] * math.pi - 0.5 * obs[20]) / 0.366
            obs, r, te, tr, info = env.step([steer, 0.8, 0.0])
        assert not (te or tr)
        half = 0.5 * info["track_width"]
        assert obs[20] == pytest.approx(info["to_middle"] / half, abs=1e-5)
        assert obs[21] == pytest.approx(info["speed_x"] * 3.6 / 300.0, rel=1e-5)
        assert obs[0] == pytest.approx(info["angle"] / math.pi, abs=1e-6)
        assert obs[28] == pytest.approx(info["rpm"] / 10000.0, rel=1e-5)
        v = info["speed_x"] * 3.6
        a, tp = info["angle"], info["track_pos"]
        assert r == pytest.approx(v * math.cos(a) - abs(v * math.sin(a)) - v * abs(tp), rel=1e-6)
        assert info["speed_kmh"] > 50 and info["gear"] >= 2  # the gearbox shifted up
        assert info["distance_raced"] > 20
    finally:
        env.close()


@needs_torcs
def test_start_position_parameter():
    env = _env(start_distance=700.0, start_lateral=-2.0, start_lateral_noise=0.0,
               start_heading_noise=0.0)
    try:
        _, info = env.reset(seed=0)
    finally:
        env.close()
    assert info["dist_from_start"] == pytest.approx(700.0, abs=0.5)
    assert info["to_middle"] == pytest.approx(-2.0, abs=0.05)
    assert info["distance_raced"] == 0.0


@needs_torcs
def test_leaving_the_track_terminates():
    env = _env()
    try:
        env.reset(seed=0)
        for _ in range(2000):
            obs, r, te, tr, info = env.step([1.0, 1.0, 0.0])  # full left, full throttle
            if te or tr:
                break
    finally:
        env.close()
    assert te and not tr
    assert info["end"] in (P.END_WALL, P.END_OFFTRACK) and info["collision"]
    assert info["end"] != P.END_OFFTRACK or abs(info["to_middle"]) > 0.5 * info["track_width"]


@needs_torcs
def test_bad_actions_raise():
    env = _env()
    try:
        env.reset(seed=0)
        with pytest.raises(ValueError, match="NaN"):
            env.step([float("nan"), 0.0, 0.0])
        with pytest.raises(ValueError, match="shape"):
            env.step([0.0, 1.0])
    finally:
        env.close()


@needs_torcs
def test_killed_torcs_truncates_then_relaunches():
    env = _env()
    try:
        env.reset(seed=0)
        env.step([0.0, 0.5, 0.0])
        old = env.worker.process.proc.pid
        os.kill(old, signal.SIGKILL)
        obs, r, te, tr, info = env.step([0.0, 0.5, 0.0])
        assert tr and not te and info["torcs_failure"] and info["end"] == P.END_FAILURE
        obs, info = env.reset(seed=1)
        assert env.worker.process.proc.pid != old and env.worker.failures == 1
        obs, r, te, tr, info = env.step([0.0, 0.5, 0.0])
        assert not (te or tr) and not info["torcs_failure"]
    finally:
        env.close()
    with pytest.raises(ChildProcessError):
        os.waitpid(old, os.WNOHANG)  # reaped: no zombie


@needs_torcs
def test_vector_equals_single_and_autoresets():
    rng = np.random.default_rng(1)
    n = 120
    actions = np.stack([np.column_stack([rng.uniform(-0.3, 0.3, n), np.full(n, 0.7),
                                         np.zeros(n)]) for _ in range(2)], axis=1)
    venv = gym.make_vec(ID, num_envs=2, vectorization_mode="vector_entry_point",
                        max_episode_steps=50)
    try:
        obs, _ = venv.reset(seed=10)
        rows = [obs]
        ended_at = None
        for t in range(n):
            obs, r, te, tr, info = venv.step(actions[t])
            keys = [k for k in info if not k.startswith("_") and k != "final_info"]
            assert all(info[f"_{k}"].shape == (2,) for k in keys)  # a mask for every key
            if (te | tr).any():
                ended_at = t
                assert info["_final_obs"].all() and tr.all()  # the time limit (50 steps)
                final = info["final_obs"]
                assert not np.array_equal(final, obs)  # obs already starts the next episode
                assert (info["distance_raced"] == 0).all()
                break
            rows.append(obs)
    finally:
        venv.close()
    assert ended_at == 49
    single = _env(max_episode_steps=50)
    try:
        for i in range(2):
            traj = _drive(single, actions[:, i], seed=10 + i)
            assert np.array_equal(traj[:50], np.array(rows)[:, i])
            assert np.array_equal(traj[50], final[i])
    finally:
        single.close()


def test_spin_must_be_a_non_negative_number():
    from mixgail.envs.torcs.launch import TorcsProcess

    for bad in (-1.0, math.nan, math.inf):
        with pytest.raises(ValueError, match="spin_us"):
            TorcsProcess(None, TorcsConfig(), "road", spin_us=bad)


@needs_torcs
def test_blocking_and_spinning_robots_give_the_same_trajectory():
    """The robot's wait for a command (spin, then block) changes timing, never results."""
    actions = np.column_stack([np.full(80, 0.1), np.full(80, 0.8), np.zeros(80)])
    runs = []
    for spin in (0.0, 500.0):
        env = _env(spin_us=spin)
        try:
            runs.append(_drive(env, actions, seed=3))
        finally:
            env.close()
    assert np.array_equal(runs[0], runs[1])


@needs_torcs
def test_vector_relaunches_a_killed_worker():
    from mixgail.envs.torcs.vector import TorcsVectorEnv

    venv = TorcsVectorEnv(num_envs=2)
    try:
        venv.reset(seed=0)
        a = np.tile([0.0, 0.5, 0.0], (2, 1))
        venv.step(a)
        old = venv.workers[1].process.proc.pid
        os.kill(old, signal.SIGKILL)
        obs, r, te, tr, info = venv.step(a)
        assert tr[1] and not te[1] and not tr[0]
        assert info["final_info"]["torcs_failure"][1]
        assert venv.workers[1].process.proc.pid != old and venv.failures == 1
        for _ in range(5):  # training goes on
            obs, r, te, tr, info = venv.step(a)
        assert not (te | tr).any()
    finally:
        venv.close()
    assert not any(w.process.alive for w in venv.workers)


@needs_torcs
def test_no_torcs_survives_kill_9_of_python():
    code = textwrap.dedent("""
        import sys, mixgail
        from mixgail.envs.torcs.vector import TorcsVectorEnv
        env = TorcsVectorEnv(num_envs=2)
        env.reset(seed=0)
        print(" ".join(str(w.process.proc.pid) for w in env.workers), flush=True)
        sys.stdin.read()
    """)
    proc = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True)
    try:
        pids = [int(p) for p in proc.stdout.readline().split()]
        assert len(pids) == 2
        proc.kill()
        proc.wait()
        deadline = time.monotonic() + 1.0
        alive = pids
        while alive and time.monotonic() < deadline:
            alive = [p for p in alive if _running(p)]
            time.sleep(0.02)
        assert not alive, f"torcs-bin {alive} survived its controller"
    finally:
        if proc.poll() is None:
            proc.kill()


def _running(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(")")[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


@needs_torcs
def test_range_finders_match_brute_force_reference():
    # wheel-2 crosses itself (a bridge over its own road).
    for track, crosses in (("g-track-1", False), ("wheel-2", True), ("alpine-1", False)):
        err, geo = _range_errors(track, episodes=12, steps=15)
        assert geo.crosses_itself() == crosses
        assert err.mean() < 0.01, f"{track}: mean range finder error {err.mean():.4f} m"


def _range_errors(track: str, episodes: int, steps: int):
    from mixgail.envs.torcs.geometry import load_track_dump, reference_ranges

    with tempfile.TemporaryDirectory() as tmp:
        dump = os.path.join(tmp, "track.txt")
        env = _env(track=track, track_dump=dump, start_distance_noise=1e6,
                   start_lateral_noise=3.0, start_heading_noise=0.4)
        rng = np.random.default_rng(0)
        poses, ranges = [], []
        try:
            for ep in range(episodes):
                obs, info = env.reset(seed=ep)
                for _ in range(steps):
                    poses.append((info["x"], info["y"], info["yaw"], info["seg_id"]))
                    ranges.append(obs[1:20].astype(np.float64) * 200.0)
                    obs, _, te, tr, info = env.step([rng.uniform(-0.3, 0.3), 0.7, 0.0])
                    if te or tr:
                        break
            geo = load_track_dump(dump)
        finally:
            env.close()
    x = np.array(poses)
    ref = reference_ranges(geo, x[:, 0], x[:, 1], x[:, 2], x[:, 3])
    return np.abs(ref - np.array(ranges)), geo


@needs_torcs
@pytest.mark.slow
def test_range_finders_on_every_installed_track():
    from mixgail.envs.torcs.install import installed_tracks

    for track in installed_tracks():
        err, _ = _range_errors(track, episodes=40, steps=25)
        assert err.mean() < 0.01, f"{track}: mean range finder error {err.mean():.4f} m"


@needs_torcs
@pytest.mark.parametrize("track", ["g-track-1", "dirt-3"])
def test_scripted_driver_laps_from_the_sensors(track):
    """Asphalt, and a dirt track that the driver only laps by planning with its friction."""
    from mixgail.envs.scripted import make_scripted_driver

    env = gym.make(ID, track=track, max_laps=1)
    try:
        driver = make_scripted_driver(env)
        obs, info = env.reset(seed=0)
        for _ in range(5000):
            obs, r, te, tr, info = env.step(driver(obs))
            if te or tr:
                break
    finally:
        env.close()
    assert te and info["end"] == P.END_FINISHED and info["collisions"] == 0
    assert info["lap"] == 1


@needs_torcs
def test_friction_ahead_reports_the_surface():
    """surfaces.xml: g-track-1 is asphalt (1.15-1.2), dirt-1 is dirt (0.9)."""
    for track, lo, hi in (("g-track-1", 1.15, 1.2), ("dirt-1", 0.9, 0.9)):
        env = _env(track=track)
        try:
            env.reset(seed=0)
            seen = [env.step(np.array([0.0, 0.5, 0.0], np.float32))[4]["friction_ahead"]
                    for _ in range(100)]
        finally:
            env.close()
        assert lo - 1e-6 <= min(seen) and max(seen) <= hi + 1e-6


@needs_torcs
def test_cli_doctor_passes():
    from mixgail.cli import main

    assert main(["torcs", "doctor", "--no-launch"]) == 0


def test_render_modes_other_than_rgb_array_are_refused():
    with pytest.raises(MixgailError, match="renders only render_mode='rgb_array'"):
        _env(render_mode="human")


@needs_torcs
def test_rgb_array_top_view_from_the_track_dump_and_the_reported_pose():
    """issue 14: Torcs-v0 renders like the built-in envs; the car is drawn where TORCS says."""
    from mixgail.envs.render import CAR_COLOUR

    env = gym.make("mixgail/Torcs-v0", render_mode="rgb_array")
    try:
        inner = env.unwrapped
        dump_dir = inner._render_dir
        _, info = env.reset(seed=0)
        for _ in range(100):
            _, _, te, tr, info = env.step(np.array([0.0, 1.0, 0.0], dtype=np.float32))
        frame = env.render()
        assert frame.shape == (480, 480, 3) and frame.dtype == np.uint8
        red = np.argwhere((np.abs(frame.astype(int) - CAR_COLOUR).sum(-1) < 30))
        assert len(red) > 0
        # The red pixels sit where the shared renderer's view puts the reported (x, y).
        from mixgail.envs.render import _View

        px = _View(inner._view.track, (480, 480), None)(np.array([info["x"], info["y"]]))
        assert np.abs(red.mean(0)[::-1] - px).max() < 8, (red.mean(0), px)
    finally:
        env.close()
    assert dump_dir is not None and not os.path.exists(dump_dir)  # the temporary dump is gone


@needs_torcs
def test_cli_render_torcs(tmp_path, capsys):
    from PIL import Image

    from mixgail.cli import main

    assert main(["render", "--env", "Torcs-v0", "--out", str(tmp_path / "t.gif"), "--max-steps", "50",
                 "--every", "10"]) == 0
    line = capsys.readouterr().out
    assert line.startswith(f"wrote {tmp_path / 't.gif'} (6 frames): mixgail/Torcs-v0, 50 steps") and "curvature" not in line
    with Image.open(tmp_path / "t.gif") as im:
        assert im.n_frames == 6


# ------------------------------------------------------------------ per-step parsing (issue 32)
def _reference_info(reply: bytes, raw_names, collisions, failed, length):
    """The info dict and reward as TorcsWorker built them before the one-unpack builder:
    numpy views of the reply, ``tolist()``, one entry at a time."""
    from mixgail.envs.torcs.worker import CURVATURE_KEY, INFO_RAW

    kind, end, events, steps = P.REPLY_HEADER.unpack_from(reply)
    raw_arr = np.frombuffer(reply, np.float64, len(raw_names), P.RAW_OFFSET).copy()
    if failed:
        end, events = P.END_FAILURE, 0
        raw_arr[raw_names.index("reward")] = 0.0
    raw = raw_arr.tolist()
    idx = {n: i for i, n in enumerate(raw_names)}
    info = {name: raw[idx[name]] for name in INFO_RAW}
    dist = raw[idx["distance_raced"]]
    info["distance_raced"] = dist
    info["progress"] = dist / length
    info["lap"] = int(max(dist, 0.0) // length)
    info["speed_kmh"] = raw[idx["speed_x"]] * 3.6
    info["gear"] = int(info["gear"])
    info["seg_id"] = int(info["seg_id"])
    info["wall_contact"] = bool(events & P.EV_WALL)
    info["car_contact"] = bool(events & P.EV_CAR)
    info["offtrack"] = bool(events & P.EV_OFFTRACK)
    info["collision"] = end in (P.END_WALL, P.END_OFFTRACK)
    info["collisions"] = collisions
    info["end"] = int(end)
    info["torcs_failure"] = failed
    curv = [i for n, i in idx.items() if n.startswith("curv_")]
    info[CURVATURE_KEY] = raw_arr[min(curv):max(curv) + 1].copy()
    return info, float(raw_arr[idx["reward"]])


def _assert_same_info(got, want):
    assert list(got) == list(want)  # same keys in the same order
    for key, value in want.items():
        if isinstance(value, np.ndarray):
            assert got[key].dtype == value.dtype and np.array_equal(got[key], value), key
        else:
            same = got[key] == value or (value != value and got[key] != got[key])  # NaN == NaN
            assert type(got[key]) is type(value) and same, key


def test_info_builder_equals_the_per_entry_reference_on_the_same_bytes():
    from mixgail.envs.torcs.worker import INFO_RAW, info_builder

    rng = np.random.default_rng(0)
    # the bridge's names, shuffled, with extra values the info does not use
    names = list(INFO_RAW) + ["reward", "torcs_laps", "steer_applied"] + [f"curv_{d:03d}" for d in range(0, 200, 10)]
    order = rng.permutation(len(names) - 20).tolist() + list(range(len(names) - 20, len(names)))
    names = tuple(names[i] for i in order)
    build = info_builder(names)
    length = 2587.5
    for k in range(50):
        raw = rng.normal(0, 500, len(names))
        raw[names.index("gear")] = rng.integers(-1, 7)
        raw[names.index("seg_id")] = rng.integers(0, 300)
        if k < 8:  # the lap count's edges: behind the line, -0.0, 0.0
            raw[names.index("distance_raced")] = (-3.0, 0.0, -0.0, 1e4)[k % 4]
        end, events = int(rng.integers(0, 9)), int(rng.integers(0, 16))
        reply = P.REPLY_HEADER.pack(P.KIND_STEP, end, events, k) + rng.random(30).astype("<f4").tobytes() \
            + raw.astype("<f8").tobytes()
        curv = [i for i, n in enumerate(names) if n.startswith("curv_")]
        curvature = np.frombuffer(reply, np.float64, len(names), P.RAW_OFFSET)[min(curv):max(curv) + 1].copy()
        info, reward = build(reply, events, end, k % 3, False, length, curvature)
        want_info, want_reward = _reference_info(reply, names, k % 3, False, length)
        _assert_same_info(info, want_info)
        assert type(reward) is float and reward == want_reward


@needs_torcs
def test_step_outputs_equal_the_reference_parsing_of_each_reply():
    """Obs, reward, termination and info of env.step against the old per-field parsing of the
    bytes the robot sent, over a fixed action sequence with episode ends."""
    from mixgail.envs.torcs.env import TERMINAL_ENDS, TRUNCATING_ENDS

    env = gym.make(ID)
    w = env.unwrapped.worker
    rng = np.random.default_rng(5)
    actions = [np.array([0.0, 0.5, 0.0], np.float32)] * 150 + list(rng.uniform([-1, 0, 0], [1, 1, 1], (250, 3))) \
        + [[0.3, 1.0, 0.0]] * 100 + [(-0.2, 2.0, -1.0)] * 50
    ends = 0
    try:
        env.reset(seed=2)
        for a in actions:
            obs, reward, te, tr, info = env.step(a)
            reply = bytes(w.process.last_reply())
            want_info, want_reward = _reference_info(reply, w.hello.raw_names, w.collisions, False, w.hello.length)
            _assert_same_info(info, want_info)
            assert type(reward) is float and reward == want_reward
            want_obs = np.frombuffer(reply, np.float32, P.OBS_DIM, P.OBS_OFFSET)
            assert obs.dtype == np.float32 and np.array_equal(obs, want_obs)
            assert obs.base is None or not np.shares_memory(obs, w._obs)  # the caller's own copy
            end = P.REPLY_HEADER.unpack_from(reply)[1]
            assert te == (end in TERMINAL_ENDS) and (tr or end not in TRUNCATING_ENDS)
            if te or tr:
                ends += 1
                env.reset()
    finally:
        env.close()
    assert ends >= 1


def test_check_action_fast_path_equals_the_general_one():
    from mixgail.envs.torcs.env import check_action

    for a in ([0.1, 0.7, 0.0], (0.25, 2.0, -1.0), np.array([0.1, 0.7, 0.3], np.float32),
              np.array([0.1, 0.7, 0.3]), np.array([1e300, -1e300, 0.0]), np.array([1, 0, 0], np.int64)):
        got = check_action(a)
        want = tuple(np.asarray(a, dtype=np.float64).tolist())
        assert got == want and all(type(v) is float for v in got)
    for bad in (np.array([np.nan, 0, 0], np.float32), np.array([0, np.inf, 0]),
                np.array([0.0, 0.0, -np.inf], np.float32)):
        with pytest.raises(ValueError, match="NaN"):
            check_action(bad)
    with pytest.raises(ValueError, match="shape"):
        check_action(np.zeros(4, np.float32))
    with pytest.raises(ValueError, match="shape"):
        check_action(np.zeros((1, 3), np.float32))


def test_step_command_bytes_are_unchanged():
    cmd = bytearray(P.pack_step(0.0, 0.0, 0.0))
    P.STEP_ACTION.pack_into(cmd, P.STEP_ACTION_OFFSET, 0.25, 0.5, 1.0)
    assert bytes(cmd) == P.pack_step(0.25, 0.5, 1.0)
