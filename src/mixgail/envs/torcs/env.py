"""``mixgail/Torcs-v0``: the real TORCS simulator (Debian's torcs 1.3.7), headless, in lockstep."""

from __future__ import annotations

import dataclasses
import inspect
import math
import os
from typing import Any

import gymnasium as gym
import numpy as np

from mixgail.envs.racing import action_space, observation_space
from mixgail.envs.torcs import protocol as P
from mixgail.envs.torcs.config import TorcsConfig
from mixgail.envs.torcs.install import find_torcs, installed_cars, installed_tracks
from mixgail.envs.torcs.placement import place_single_env
from mixgail.envs.torcs.render import TorcsTopView
from mixgail.envs.torcs.worker import TorcsWorker
from mixgail.errors import MixgailError

__all__ = ["TorcsEnv", "make_config", "check_action", "TERMINAL_ENDS", "TRUNCATING_ENDS"]

TERMINAL_ENDS = frozenset({P.END_WALL, P.END_OFFTRACK, P.END_BACKWARDS, P.END_STALL,
                           P.END_FINISHED, P.END_DAMAGE, P.END_FUEL})
"""Ends caused by the car's state: ``terminated``."""
TRUNCATING_ENDS = frozenset({P.END_TORCS, P.END_FAILURE})
"""Ends imposed from outside the car's state (TORCS's lap-time limit or removal of the car, a
lost TORCS process): ``truncated``, so learners bootstrap from the last observation."""


def make_config(config: dict[str, Any], owner: type | None = None) -> tuple[TorcsConfig, str]:
    """A validated :class:`TorcsConfig` and the track's category. ``owner``'s own keyword
    arguments (its ``__init__``'s) are named beside the config's fields when a key is unknown.

    Raises:
        MixgailError: an unknown key, bad parameters, TORCS not installed, unknown track or car.
    """
    unknown = sorted(set(config) - {f.name for f in dataclasses.fields(TorcsConfig)})
    if unknown:
        named = (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)
        own = [] if owner is None else [name for name, param in inspect.signature(owner).parameters.items()
                                        if param.kind in named]
        known = ", ".join(own + [f.name for f in dataclasses.fields(TorcsConfig)])
        raise MixgailError(f"Torcs-v0: unknown option(s) {', '.join(map(repr, unknown))}; it takes {known}")
    try:
        cfg = TorcsConfig(**config)
    except TypeError as exc:
        raise MixgailError(f"Torcs-v0: {exc}") from None
    category = cfg.check_installed(installed_tracks(), installed_cars())
    return cfg, category


_FLOAT_DTYPES = (np.dtype(np.float32), np.dtype(np.float64))
_isfinite = math.isfinite


def check_action(action: Any) -> tuple[float, float, float]:
    """``(steer, throttle, brake)`` from a (3,) action.

    Raises:
        ValueError: wrong shape, non-numeric, NaN or inf (never clipped away silently).
    """
    if type(action) is np.ndarray and action.shape == (3,) and action.dtype in _FLOAT_DTYPES:
        # The policies' case, without the float64 array: float32 -> Python float is exact.
        steer, throttle, brake = action.tolist()
        if _isfinite(steer) and _isfinite(throttle) and _isfinite(brake):
            return steer, throttle, brake
    try:
        a = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"Torcs-v0: action must be numeric with shape (3,), got {action!r}") from None
    if a.shape != (3,):
        raise ValueError(f"Torcs-v0: action must have shape (3,), got {a.shape}")
    steer, throttle, brake = a.tolist()
    if not (math.isfinite(steer) and math.isfinite(throttle) and math.isfinite(brake)):
        raise ValueError(f"Torcs-v0: action contains NaN or inf: {a}")
    return steer, throttle, brake


class TorcsEnv(gym.Env):
    """A car in the real TORCS racing simulator, observed through the 29 TORCS sensors.

    ## Description
    Debian's stock ``torcs`` 1.3.7 runs a practice race from the console (no window, OpenGL
    or sound) with mixgail's bridge robot at the wheel. Every 0.02 s of simulated time (one
    env step: TORCS's robot period) the robot sends the sensors and waits for the action, so
    TORCS runs as fast as the CPU allows (bench/results/torcs_speed.json). A reset
    ends the race in-process and starts the next one (a few ms); TORCS is relaunched only
    when it dies. Build the robot once with ``mixgail torcs install``.

    ## Action Space
    ``Box([-1, 0, 0], [1, 1, 1], (3,), float32)``: steer (+1 = full left: TORCS's steering
    lock of the car), throttle, brake, as in Racing-v0. The gears are automatic (the robot
    shifts up near the rev limit and down when the lower gear has room). Finite values outside
    the bounds are clipped; NaN or inf raise ``ValueError``.

    ## Observation Space
    ``Box((29,), float32)``, Racing-v0's layout and scaling: 0 ``angle / pi`` (track axis
    minus car heading); 1-19 range finders at -90..+90 degrees (clockwise: 1 looks left, 10
    ahead, 19 right), distance to the main track's edge / 200 m, ray-cast by the robot along
    the connected track segments (a road that crosses this one is not an edge; all 0 while the
    car's centre is off the track); 20 ``trackPos`` (+1 left edge, -1 right edge, clipped to
    [-2, 2]); 21-23 speed x, y, z in the car frame, km/h / 300; 24-27 wheel spin rates (FR,
    FL, RR, RL) rad/s / 100; 28 engine rpm / 10000.

    ## Rewards
    The true reward (evaluation and experts only), Racing-v0's form on TORCS's values after
    the step: ``r = v cos(angle) - |v sin(angle)| - v |trackPos|`` with ``v`` the forward
    speed in km/h, ``angle`` in rad, ``trackPos`` unclipped. 200 km/h on the centre line earns
    200 per step (0.02 s).

    ## Starting State
    ``start_distance`` m from the start line (None: the track's grid, just before the line)
    plus ``U(-1, 1) * start_distance_noise``, ``start_lateral + U(-1, 1) *
    start_lateral_noise`` m left of the centre line, turned ``start_heading + U(-1, 1) *
    start_heading_noise`` rad from the track direction; at rest. The draws come from
    ``self.np_random`` (lateral, heading, distance, on every reset). TORCS itself is
    deterministic: same seed and actions, same trajectory.

    ## Episode End
    Terminated on wall contact (TORCS's wall-collision flag; ``end_on_wall``), when the car's
    centre leaves the main track by more than ``offtrack_margin`` m, when driving backwards
    (pointing against the track for ``backward_steps`` steps in a row, or ``backward_distance``
    m behind the furthest point reached), when stalled (slower than ``stall_speed`` km/h for
    ``stall_steps`` steps in a row), after ``max_laps`` laps' distance, when the damage exceeds
    ``max_damage`` (or TORCS declares the car broken), and out of fuel. Truncated at the time
    limit (registration: 5000 steps = 100 s), when TORCS ends the episode on its own (lap-time
    limit, removal of the car) and when the TORCS process dies (``info["torcs_failure"]``; the
    next reset relaunches it).

    ## Info
    TORCS's raw SI values: ``x, y, z`` (m), ``yaw``, ``angle`` (rad), ``speed_x, speed_y,
    speed_z`` (m/s), ``yaw_rate`` (rad/s), ``to_middle`` (m, + left), ``track_width``,
    ``track_pos``, ``dist_from_start`` (m), ``rpm``, ``gear``, ``damage``, ``fuel`` (l), lap
    times ``cur_lap_time, last_lap_time, best_lap_time`` (s), ``sim_time`` (s),
    ``friction_ahead`` (the road's lowest friction coefficient over the next 190 m: asphalt
    1.2-1.4, dirt 0.6-0.9); episode facts:
    ``distance_raced`` (m), ``progress`` (laps' fraction), ``lap`` (completed laps' distance),
    ``speed_kmh``; collision bits of this step ``wall_contact``, ``car_contact``, ``offtrack``;
    ``collision`` (the episode ended at a wall or off the track), ``collisions`` (wall
    contacts this episode), ``end`` (0 running, 1 wall, 2 off track, 3 backwards, 4 stall,
    5 finished, 6 damage, 7 fuel, 8 TORCS, 9 failure), ``torcs_failure``; and
    ``curvature_ahead`` (20,) the signed track curvature (1/m, + left) every 10 m ahead of
    the car (what the scripted driver reads besides the sensors).

    ## Arguments
    ``gymnasium.make("mixgail/Torcs-v0", **config)`` with any field of :class:`TorcsConfig`:
    ``track`` ("g-track-1"; an unknown name lists the installed ones), ``car``
    ("car1-trb1"), ``skill_level`` ("pro"), start pose and noise, ``damage_factor``,
    ``max_damage``, ``fuel``, ``fuel_factor``, ``max_laps``, ``offtrack_margin``,
    ``end_on_wall``, ``stall_speed``, ``stall_steps``, ``backward_steps``,
    ``backward_distance``. Env arguments: ``max_episode_steps`` (an internal time limit),
    ``cpu`` (pin TORCS to this CPU), ``placement`` (True: TORCS and the controlling thread
    share one CPU unless this process's affinity was already restricted; the thread's affinity
    is restored on close; False: only ``cpu`` pins, see ``placement.py``),
    ``launch_timeout`` (10 s), ``step_timeout`` (30 s),
    ``controller_timeout`` (the robot quits after this long without a command, 3600 s),
    ``spin_us`` (the robot polls this long for the next command before it blocks: 0, best
    when TORCS and the controller share a CPU; see ``TorcsProcess``).

    ## Rendering
    ``render_mode="rgb_array"``: a 480 x 480 top view of the whole circuit, drawn from the
    robot's segment dump and the reported pose (:mod:`mixgail.envs.torcs.render`).

    ## Version History
    * v0: initial version.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(self, render_mode: str | None = None, max_episode_steps: int | None = None,
                 cpu: int | None = None, launch_timeout: float = 10.0,
                 step_timeout: float = 30.0, controller_timeout: float = 3600.0,
                 track_dump: str | None = None, spin_us: float = 0.0, placement: bool = True,
                 **config: Any):
        if render_mode not in (None, "rgb_array"):
            raise MixgailError(f"Torcs-v0 renders only render_mode='rgb_array' (a top view drawn from the track "
                               f"and the car's pose; TORCS itself runs without graphics), got {render_mode!r}")
        if max_episode_steps is not None and (not isinstance(max_episode_steps, int)
                                              or max_episode_steps < 1):
            raise MixgailError(f"max_episode_steps must be an int >= 1 or None, got "
                               f"{max_episode_steps!r}")
        self.config, category = make_config(config, type(self))
        self.render_mode = render_mode
        self._render_dir: str | None = None
        if render_mode == "rgb_array" and track_dump is None:  # the top view needs the track's segments
            import tempfile

            self._render_dir = tempfile.mkdtemp(prefix="mixgail-torcs-view-")
            track_dump = os.path.join(self._render_dir, "track.txt")
        self.max_episode_steps = max_episode_steps
        self.observation_space = observation_space()
        self.action_space = action_space()
        paths = find_torcs()
        cpu, self._controller_pin = place_single_env(cpu, placement)
        self.cpu = cpu
        """The CPU torcs-bin is pinned to (None: not pinned)."""
        try:
            self.worker = TorcsWorker(paths, self.config, category, cpu=cpu,
                                      launch_timeout=launch_timeout, step_timeout=step_timeout,
                                      controller_timeout=controller_timeout, track_dump=track_dump,
                                      spin_us=spin_us)
        except BaseException:
            if self._controller_pin is not None:
                self._controller_pin.release()
            if self._render_dir is not None:
                import shutil

                shutil.rmtree(self._render_dir, ignore_errors=True)
            raise
        self._steps = 0
        self._started = False
        self._view = TorcsTopView(track_dump, self.config.track) if render_mode == "rgb_array" else None

    @property
    def hello(self) -> P.Hello | None:
        """What the robot reported about the track (None before the first reset)."""
        return self.worker.hello

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        r = self.worker.reset(self.np_random)
        self._steps = 0
        self._started = True
        info = self.worker.info()
        if self._view is not None:
            self._view.reset(info)
        return r.obs.copy(), info

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if not self._started:
            raise RuntimeError("Torcs-v0: call reset() before step()")
        steer, throttle, brake = check_action(action)
        worker = self.worker
        r = worker.step(steer, throttle, brake)
        self._steps += 1
        end = r.end
        terminated = end in TERMINAL_ENDS
        truncated = end in TRUNCATING_ENDS or (
            not terminated and self.max_episode_steps is not None
            and self._steps >= self.max_episode_steps)
        if r.failed:
            self._started = False  # the process is gone: only reset() goes on
        info, reward = worker.info_and_reward()
        if self._view is not None:
            self._view.step(info)
        return r.obs.copy(), reward, terminated, truncated, info

    def render(self) -> np.ndarray | None:
        """``rgb_array``: the top view (:mod:`mixgail.envs.torcs.render`) after the last reset or
        step; None without a render mode."""
        if self._view is None:
            return None
        if not self._view.ready:
            raise RuntimeError("Torcs-v0: call reset() before render()")
        return self._view.frame()

    def close(self) -> None:
        self.worker.close()
        if self._render_dir is not None:
            import shutil

            shutil.rmtree(self._render_dir, ignore_errors=True)
            self._render_dir = None
        if self._controller_pin is not None:
            self._controller_pin.release()
            self._controller_pin = None
        super().close()

    @property
    def config_dict(self) -> dict[str, Any]:
        """The env's parameters as a plain dict."""
        return self.config.as_dict()
