"""``mixgail/Racing-v0``: a TORCS-like racing car with the 29 TORCS (SCR) sensor values.

This module holds the single env :class:`RacingEnv` and the batch simulation core
:class:`RacingSim` that both it (a batch of one) and :class:`~mixgail.envs.racing_vector.
RacingVectorEnv` step, so the two give identical trajectories by construction. One control
step of the whole batch is one call of a fused numba kernel (physics sub-steps from
:mod:`mixgail.envs.car_dynamics`, centre-line projection from :mod:`mixgail.envs.track`, range
finders from :mod:`mixgail.envs.raycast`, observation, reward and episode end): no Python loop
over cars or rays in the hot path.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numba import njit, prange

from mixgail.envs import car_dynamics as cd
from mixgail.envs.raycast import numba_parallel, ray_distance
from mixgail.envs.track import Track, project_point
from mixgail.envs.tracks import TRACK_NAMES, make_track
from mixgail.errors import MixgailError

__all__ = [
    "ACT_DIM",
    "OBS_DIM",
    "RANGE_ANGLES_DEG",
    "RacingConfig",
    "RacingEnv",
    "RacingSim",
    "action_space",
    "check_actions",
    "observation_space",
    "progress_reward",
    "resolve_track",
]

# --- observation layout -----------------------------------------------------------------
OBS_DIM = 29
ACT_DIM = 3
OBS_ANGLE = 0
OBS_TRACK = slice(1, 20)
OBS_TRACK_POS = 20
OBS_SPEED_X, OBS_SPEED_Y, OBS_SPEED_Z = 21, 22, 23
OBS_WHEEL_SPIN = slice(24, 28)
OBS_RPM = 28
RANGE_ANGLES_DEG = tuple(float(a) for a in range(-90, 91, 10))
"""Range finder directions relative to the car axis, degrees, measured *clockwise* as in
TORCS's SCR server: sensor 0 looks 90 degrees to the left, 9 straight ahead, 18 to the right."""
MAX_RANGE = 200.0
"""Range finder reach (m); readings are divided by it."""
SPEED_SCALE = 300.0  # km/h
WHEEL_SPIN_SCALE = 100.0  # rad/s
RPM_SCALE = 10000.0

_KMH = 3.6
# Termination reasons (info["end"]): why the episode ended at this step.
END_NONE, END_COLLISION, END_BACKWARDS, END_STALL, END_FINISHED = 0, 1, 2, 3, 4
END_NAMES = ("", "collision", "backwards", "stall", "finished")


def observation_space() -> spaces.Box:
    """The (29,) float32 observation space (bounds per block; see :class:`RacingEnv`)."""
    low = np.empty(OBS_DIM, dtype=np.float32)
    high = np.empty(OBS_DIM, dtype=np.float32)
    low[OBS_ANGLE], high[OBS_ANGLE] = -1.0, 1.0
    low[OBS_TRACK], high[OBS_TRACK] = 0.0, 1.0
    low[OBS_TRACK_POS], high[OBS_TRACK_POS] = -2.0, 2.0
    low[OBS_SPEED_X:OBS_SPEED_Z + 1], high[OBS_SPEED_X:OBS_SPEED_Z + 1] = -2.0, 2.0
    low[OBS_WHEEL_SPIN], high[OBS_WHEEL_SPIN] = -5.0, 5.0
    low[OBS_RPM], high[OBS_RPM] = 0.0, 1.0
    return spaces.Box(low, high, dtype=np.float32)


def action_space() -> spaces.Box:
    """The (3,) float32 action space: steer in [-1, 1] (+ left), throttle and brake in [0, 1]."""
    return spaces.Box(np.array([-1.0, 0.0, 0.0], dtype=np.float32),
                      np.array([1.0, 1.0, 1.0], dtype=np.float32), dtype=np.float32)


def progress_reward(speed_x_kmh: np.ndarray, angle: np.ndarray, track_pos: np.ndarray) -> np.ndarray:
    """The true (evaluation) reward of Racing-v0, gym_torcs's progress reward, per control step:

        r = speed_x cos(angle) - |speed_x sin(angle)| - speed_x |trackPos|

    with ``speed_x`` the car's longitudinal speed in km/h, ``angle`` the angle between the car
    and the track axis in radians and ``trackPos`` the signed distance from the centre line
    over the half width. All arrays ``(B,)``; returns ``(B,)`` float64.
    """
    v = np.asarray(speed_x_kmh, dtype=np.float64)
    a = np.asarray(angle, dtype=np.float64)
    return v * np.cos(a) - np.abs(v * np.sin(a)) - v * np.abs(np.asarray(track_pos))


def _is_number(v: Any) -> bool:
    return (isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)
            and math.isfinite(v))


def _is_int(v: Any) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, bool)


@dataclass(frozen=True)
class RacingConfig:
    """Parameters of ``mixgail/Racing-v0`` (units as stated; speeds in km/h like TORCS)."""

    track: str | Track = "oval"
    """A built-in track name (built at the "racing" scale) or a Track."""
    track_seed: int | None = None
    """Seed of a ``track="random"`` circuit (None: seed 0, so every env draws the same one)."""
    dt: float = 0.05
    """Control period, s (20 Hz)."""
    substeps: int = 10
    """Physics sub-steps per control step (dt / substeps must be <= 0.01 s)."""
    start_speed: float = 0.0
    """Speed at the start, km/h (0: standing start)."""
    start_lateral_noise: float = 0.5
    """Start position: uniform lateral offset in +-this, m."""
    start_heading_noise: float = 0.02
    """Start heading: uniform offset from the track direction in +-this, rad."""
    max_laps: int | None = None
    """End the episode (terminated) after this many laps; None: only the time limit."""
    stall_speed: float = 5.0
    """Below this forward speed (km/h) a step counts as stalled."""
    stall_steps: int = 100
    """Terminate after this many stalled steps in a row (5 s at the default dt)."""
    backward_steps: int = 20
    """Terminate after this many steps in a row pointing against the track (cos(angle) < 0)."""
    backward_distance: float = 20.0
    """Terminate when the car falls this far (m) behind the furthest point it reached."""
    car: cd.CarParams | None = None
    """The car's physical constants (None: :class:`~mixgail.envs.car_dynamics.CarParams()`)."""

    def __post_init__(self) -> None:
        def check(cond: bool, msg: str) -> None:
            if not cond:
                raise MixgailError(f"Racing-v0: {msg}")

        check(isinstance(self.track, (str, Track)),
              f"track must be a track name or a Track, got {self.track!r}")
        if isinstance(self.track, str):
            check(self.track in TRACK_NAMES,
                  f"unknown track {self.track!r}; known tracks: {', '.join(TRACK_NAMES)}")
        check(self.track_seed is None or _is_int(self.track_seed),
              f"track_seed must be an int or None, got {self.track_seed!r}")
        check(self.car is None or isinstance(self.car, cd.CarParams),
              f"car must be a CarParams or None, got {type(self.car).__name__}")
        for name in ("dt", "start_speed", "start_lateral_noise", "start_heading_noise",
                     "stall_speed", "backward_distance"):
            check(_is_number(getattr(self, name)),
                  f"{name} must be a finite number, got {getattr(self, name)!r}")
        for name in ("substeps", "stall_steps", "backward_steps"):
            v = getattr(self, name)
            check(_is_int(v) and v >= 1, f"{name} must be an int >= 1, got {v!r}")
        check(0.0 < self.dt <= 0.5, f"dt must be in (0, 0.5] s, got {self.dt}")
        check(self.dt / self.substeps <= 0.01 + 1e-12,
              f"dt / substeps = {self.dt / self.substeps:.4f} s is too coarse for the tyre "
              "dynamics (<= 0.01 s: use more substeps)")
        check(0.0 <= self.start_speed <= 300.0,
              f"start_speed must be in [0, 300] km/h, got {self.start_speed}")
        check(0.0 <= self.start_heading_noise <= 0.5,
              f"start_heading_noise must be in [0, 0.5] rad, got {self.start_heading_noise}")
        check(self.start_lateral_noise >= 0.0,
              f"start_lateral_noise must be >= 0 m, got {self.start_lateral_noise}")
        check(self.max_laps is None or (_is_int(self.max_laps) and self.max_laps >= 1),
              f"max_laps must be an int >= 1 or None, got {self.max_laps!r}")
        check(self.stall_speed >= 0.0, f"stall_speed must be >= 0 km/h, got {self.stall_speed}")
        check(self.backward_distance > 0.0,
              f"backward_distance must be > 0 m, got {self.backward_distance}")

    @property
    def car_params(self) -> cd.CarParams:
        """The car constants (the default car when ``car`` is None)."""
        return cd.CarParams() if self.car is None else self.car


def resolve_track(track: str | Track, seed: int | None) -> Track:
    """A Track from a name (built at the "racing" scale; seed None means 0) or passed through."""
    if isinstance(track, Track):
        return track
    return make_track(track, seed=0 if seed is None else seed, scale="racing")


# ---------------------------------------------------------------------- kernels
# Scalars travel to the kernels packed in one float64 vector (each numba argument costs
# unboxing time on every call); these are its slots.
(_C_DT, _C_SUBSTEPS, _C_HALF_LEN, _C_HALF_WID, _C_STALL_SPEED, _C_STALL_STEPS,
 _C_BACK_STEPS, _C_BACK_DIST, _C_MAX_LAPS, _C_MAX_STEPS, _C_LENGTH, _C_CELL) = range(12)
_NCFG = 12
# Per-car float counters (B, 3) and int counters (B, 6): their columns.
_F_S, _F_DIST, _F_BEST = range(3)
_I_IDX, _I_LAPS, _I_STEPS, _I_BACK, _I_STALL, _I_COLL = range(6)


@njit(cache=True, inline="always")
def _wrap_pi(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@njit(cache=True)
def _frame(tr, closed, px, py, hint):
    """Projection of (px, py) onto the centre line, with the track heading and half width
    interpolated between the centre points of the segment.

    ``tr`` is the track tuple ``(centre, seg_vec, seg_len, s_pts, tangent, half_width)``.
    Returns ``(s, lateral, idx, heading, half_width)``.
    """
    centre, seg_vec, seg_len, s_pts, tangent, half_width = tr
    s, lat, i = project_point(centre, seg_vec, seg_len, s_pts, closed, px, py, hint)
    j = i + 1 if i + 1 < centre.shape[0] else 0
    ln = seg_len[i]
    t = ((px - centre[i, 0]) * seg_vec[i, 0] + (py - centre[i, 1]) * seg_vec[i, 1]) / (ln * ln)
    t = min(max(t, 0.0), 1.0)
    tx = (1.0 - t) * tangent[i, 0] + t * tangent[j, 0]
    ty = (1.0 - t) * tangent[i, 1] + t * tangent[j, 1]
    hw = (1.0 - t) * half_width[i] + t * half_width[j]
    return s, lat, i, math.atan2(ty, tx), hw


@njit(cache=True)
def _observe(st, i, hint, tr, closed, walls, grid, ray_offsets, p, cfg, obs):
    """Fill ``obs[i]`` (29,) for car ``i``; returns ``(s, idx, angle, track_pos, lat,
    heading, half_width)``.

    ``grid`` is ``(origin, start, items, nx, ny)`` of the track's wall grid.
    """
    g_origin, g_start, g_items, g_nx, g_ny = grid
    x, y, yaw = st[i, cd.X], st[i, cd.Y], st[i, cd.YAW]
    s, lat, idx, heading, hw = _frame(tr, closed, x, y, hint)
    angle = _wrap_pi(heading - yaw)
    track_pos = lat / hw
    obs[i, 0] = angle / math.pi
    for k in range(ray_offsets.shape[0]):
        d = ray_distance(walls, g_origin, cfg[_C_CELL], g_nx, g_ny, g_start, g_items, x, y,
                         yaw - ray_offsets[k], MAX_RANGE)
        obs[i, 1 + k] = d / MAX_RANGE
    obs[i, 20] = min(max(track_pos, -2.0), 2.0)
    obs[i, 21] = min(max(st[i, cd.VX] * _KMH / SPEED_SCALE, -2.0), 2.0)
    obs[i, 22] = min(max(st[i, cd.VY] * _KMH / SPEED_SCALE, -2.0), 2.0)
    obs[i, 23] = 0.0  # flat tracks: no vertical speed
    # Wheel spin rates in TORCS order (FR, FL, RR, RL): the outer wheel of a turn rolls faster.
    dw = st[i, cd.YAW_RATE] * p[cd.P_HALF_TRACK] / p[cd.P_R]
    obs[i, 24] = min(max((st[i, cd.OMEGA_F] + dw) / WHEEL_SPIN_SCALE, -5.0), 5.0)
    obs[i, 25] = min(max((st[i, cd.OMEGA_F] - dw) / WHEEL_SPIN_SCALE, -5.0), 5.0)
    obs[i, 26] = min(max((st[i, cd.OMEGA_R] + dw) / WHEEL_SPIN_SCALE, -5.0), 5.0)
    obs[i, 27] = min(max((st[i, cd.OMEGA_R] - dw) / WHEEL_SPIN_SCALE, -5.0), 5.0)
    obs[i, 28] = min(max(st[i, cd.RPM] / RPM_SCALE, 0.0), 1.0)
    return s, idx, angle, track_pos, lat, heading, hw


@njit(cache=True)
def _footprint_out(st, i, s, lat, heading, hw, closed, half_len, half_wid):
    """Whether a corner of car ``i``'s body is past a track edge (the walls stand on the
    edges) or, on an open track, behind the start wall.

    The corners are placed in the centre line's local frame at the car's projection (``s``,
    ``lat``, track ``heading``, half width ``hw``): exact on straights, and on a curve of
    radius R off by at most (body length / 2)^2 / (2 R), under 8 cm on the tightest built-in
    curve (34 m). Four exact projections would cost more than the rest of the step.
    """
    rel = st[i, cd.YAW] - heading
    c, sn = math.cos(rel), math.sin(rel)
    # Corner offsets along (x_t) and across (y_t) the track: the body's half extents rotated.
    along = abs(half_len * c) + abs(half_wid * sn)
    across = abs(half_len * sn) + abs(half_wid * c)
    if abs(lat) + across > hw:
        return True
    return (not closed) and s - along < 0.0


@njit(cache=True)
def _reset_kernel(st, envs, x, y, yaw, speed, fc, ic, tr, closed, walls, grid, ray_offsets,
                  gear_total, p, cfg, obs):
    """Start cars ``envs`` (K,) at poses ``x, y, yaw`` (K,) rolling at ``speed`` m/s in the gear
    the gearbox would pick, clear their counters and observe them (global projection)."""
    to_rpm = 60.0 / (2.0 * math.pi)
    for j in range(envs.shape[0]):
        i = envs[j]
        for k in range(st.shape[1]):
            st[i, k] = 0.0
        st[i, cd.X], st[i, cd.Y], st[i, cd.YAW] = x[j], y[j], yaw[j]
        st[i, cd.VX] = speed
        st[i, cd.OMEGA_F] = speed / p[cd.P_R]
        st[i, cd.OMEGA_R] = speed / p[cd.P_R]
        gear = 1
        while (gear < gear_total.shape[0]
               and st[i, cd.OMEGA_R] * gear_total[gear - 1] * to_rpm >= p[cd.P_UP]):
            gear += 1
        st[i, cd.GEAR] = gear
        st[i, cd.RPM] = max(st[i, cd.OMEGA_R] * gear_total[gear - 1] * to_rpm, p[cd.P_IDLE])
        st[i, cd.SHIFT_T] = p[cd.P_SHIFT_TIME]
        for k in range(ic.shape[1]):
            ic[i, k] = 0
        s, idx, _, _, _, _, _ = _observe(st, i, -1, tr, closed, walls, grid, ray_offsets, p,
                                         cfg, obs)
        fc[i, _F_S] = s
        fc[i, _F_DIST] = 0.0
        fc[i, _F_BEST] = 0.0
        ic[i, _I_IDX] = idx


@njit(cache=True)
def _step_one(i, st, actions, p, gears, torque, tr, closed, walls, grid, ray_offsets, cfg,
              fc, ic, obs, reward, terminated, truncated, end):
    """One control step of car ``i``: physics, sensors, reward, episode end."""
    substeps = int(cfg[_C_SUBSTEPS])
    h = cfg[_C_DT] / substeps
    # Clip to the action bounds here (cheaper than in numpy); NaN was rejected before.
    steer = min(max(actions[i, 0], -1.0), 1.0)
    throttle = min(max(actions[i, 1], 0.0), 1.0)
    brake = min(max(actions[i, 2], 0.0), 1.0)
    for _ in range(substeps):
        cd._substep(st, i, steer, throttle, brake, p, gears, torque, h)
    s, k, angle, track_pos, lat, heading, hw = _observe(st, i, ic[i, _I_IDX], tr, closed, walls,
                                                        grid, ray_offsets, p, cfg, obs)
    length = cfg[_C_LENGTH]
    ds = s - fc[i, _F_S]
    if closed:  # crossing the start line jumps s by one lap
        if ds > 0.5 * length:
            ds -= length
        elif ds < -0.5 * length:
            ds += length
    fc[i, _F_S] = s
    ic[i, _I_IDX] = k
    dist = fc[i, _F_DIST] + ds
    fc[i, _F_DIST] = dist
    fc[i, _F_BEST] = max(fc[i, _F_BEST], dist)
    ic[i, _I_STEPS] += 1
    # The true reward, gym_torcs's progress (see progress_reward), speed in km/h.
    v = st[i, cd.VX] * _KMH
    reward[i] = v * math.cos(angle) - abs(v * math.sin(angle)) - v * abs(track_pos)
    # Laps: completed laps on a closed track; an open track is one "lap" to its end.
    if closed:
        ic[i, _I_LAPS] = max(math.floor(dist / length), 0)
    elif s >= length:
        ic[i, _I_LAPS] = 1
    ic[i, _I_BACK] = ic[i, _I_BACK] + 1 if math.cos(angle) < 0.0 else 0
    ic[i, _I_STALL] = ic[i, _I_STALL] + 1 if abs(v) < cfg[_C_STALL_SPEED] else 0
    why = END_NONE
    if _footprint_out(st, i, s, lat, heading, hw, closed, cfg[_C_HALF_LEN], cfg[_C_HALF_WID]):
        why = END_COLLISION
        ic[i, _I_COLL] += 1
    elif ic[i, _I_BACK] >= cfg[_C_BACK_STEPS] or dist < fc[i, _F_BEST] - cfg[_C_BACK_DIST]:
        why = END_BACKWARDS
    elif ic[i, _I_STALL] >= cfg[_C_STALL_STEPS]:
        why = END_STALL
    elif (not closed and s >= length) or (0 < cfg[_C_MAX_LAPS] <= ic[i, _I_LAPS]):
        why = END_FINISHED
    end[i] = why
    terminated[i] = why != END_NONE
    truncated[i] = why == END_NONE and 0 < cfg[_C_MAX_STEPS] <= ic[i, _I_STEPS]


@njit(cache=True)
def _step_serial(st, actions, p, gears, torque, tr, closed, walls, grid, ray_offsets, cfg,
                 fc, ic, obs, reward, terminated, truncated, end):
    for i in range(st.shape[0]):
        _step_one(i, st, actions, p, gears, torque, tr, closed, walls, grid, ray_offsets, cfg,
                  fc, ic, obs, reward, terminated, truncated, end)


@njit(cache=True, parallel=True)
def _step_parallel(st, actions, p, gears, torque, tr, closed, walls, grid, ray_offsets, cfg,
                   fc, ic, obs, reward, terminated, truncated, end):
    for i in prange(st.shape[0]):
        _step_one(i, st, actions, p, gears, torque, tr, closed, walls, grid, ray_offsets, cfg,
                  fc, ic, obs, reward, terminated, truncated, end)


# ------------------------------------------------------------------ simulation
class RacingSim:
    """B racing cars on one track, stepped together: the simulation core of Racing-v0.

    State: ``state`` (B, NSTATE) float64 car states (columns in
    :mod:`mixgail.envs.car_dynamics`); per-car counters ``s`` (arc length of the projection,
    m), ``distance`` (distance raced along the centre line, unwrapped over laps, m), ``best``
    (furthest distance this episode), ``idx`` (centre segment), ``laps``, ``elapsed`` (steps),
    ``collisions`` (all (B,)); ``obs`` (B, 29) float32 holds the current observations. One
    kernel call steps every car: serial by default (on a small machine that runs several jobs
    at once, numba threads compete with the other jobs and a parallel loop runs *slower*),
    threaded over the cars with ``MIXGAIL_NUMBA_PARALLEL=1`` for B >= 128.
    Randomness comes from the caller's Generators (:meth:`reset_envs`), so the single env and
    each sub-env of the batched env draw the same numbers.
    """

    _PARALLEL_MIN_ENVS = 128  # below this the thread hand-off costs more than it saves

    def __init__(self, num_envs: int, config: RacingConfig,
                 max_episode_steps: int | None = None):
        if not (_is_int(num_envs) and num_envs >= 1):
            raise MixgailError(f"num_envs must be an int >= 1, got {num_envs!r}")
        if max_episode_steps is not None and not (_is_int(max_episode_steps)
                                                  and max_episode_steps >= 1):
            raise MixgailError(
                f"max_episode_steps must be an int >= 1 or None, got {max_episode_steps!r}")
        self.num_envs = int(num_envs)
        self.config = config
        self.car = config.car_params
        self.track = tr = resolve_track(config.track, config.track_seed)
        free = float(tr.half_width.min()) - 0.5 * np.hypot(self.car.length, self.car.width)
        if config.start_lateral_noise >= free:
            raise MixgailError(
                f"Racing-v0: start_lateral_noise = {config.start_lateral_noise} m does not fit "
                f"the car in the track (at most {max(free, 0.0):.2f} m)")
        self.max_episode_steps = max_episode_steps
        self.span = tr.length - tr.start_s  # start-to-finish distance (one lap if closed)
        self._p, self._gears, self._torque = self.car.pack()
        self._gear_total = self._gears * self.car.final_drive
        g = tr.grid
        self._tr = (tr.centre, tr.seg_vec, tr.seg_len, tr.s, tr.tangent, tr.half_width)
        self._grid = (g.origin, g.start, g.items, int(g.nx), int(g.ny))
        self._cfg = np.zeros(_NCFG)
        self._cfg[[_C_DT, _C_SUBSTEPS, _C_HALF_LEN, _C_HALF_WID, _C_STALL_SPEED, _C_STALL_STEPS,
                   _C_BACK_STEPS, _C_BACK_DIST, _C_MAX_LAPS, _C_MAX_STEPS, _C_LENGTH,
                   _C_CELL]] = [
            config.dt, config.substeps, 0.5 * self.car.length, 0.5 * self.car.width,
            config.stall_speed, config.stall_steps, config.backward_steps,
            config.backward_distance, config.max_laps or 0, max_episode_steps or 0, tr.length,
            g.cell]
        # Range finder directions: world angle = yaw - offset (clockwise offsets, SCR order).
        self.ray_offsets = np.deg2rad(np.asarray(RANGE_ANGLES_DEG, dtype=np.float64))
        b = self.num_envs
        self.state = np.zeros((b, cd.NSTATE))
        self._fc = np.zeros((b, 3))
        self._ic = np.zeros((b, 6), dtype=np.int64)
        self.obs = np.zeros((b, OBS_DIM), dtype=np.float32)
        self.rewards = np.zeros(b)
        self.terminated = np.zeros(b, dtype=bool)
        self.truncated = np.zeros(b, dtype=bool)
        self.end = np.zeros(b, dtype=np.int64)
        parallel = numba_parallel() and b >= self._PARALLEL_MIN_ENVS
        self._kernel = _step_parallel if parallel else _step_serial
        # Start pose: on the centre line at start_s, facing along the track.
        self._start_xy = tr.point_at(tr.start_s)[0]
        self._start_heading = float(tr.heading_at(tr.start_s)[0])

    # Views of the packed counters, (B,) each.
    s = property(lambda self: self._fc[:, _F_S], doc="(B,) arc length of the projection, m.")
    distance = property(lambda self: self._fc[:, _F_DIST],
                        doc="(B,) distance raced along the centre line this episode, m.")
    best = property(lambda self: self._fc[:, _F_BEST], doc="(B,) furthest distance reached, m.")
    idx = property(lambda self: self._ic[:, _I_IDX], doc="(B,) centre segment index.")
    laps = property(lambda self: self._ic[:, _I_LAPS], doc="(B,) completed laps.")
    elapsed = property(lambda self: self._ic[:, _I_STEPS], doc="(B,) steps this episode.")
    collisions = property(lambda self: self._ic[:, _I_COLL], doc="(B,) wall hits this episode.")

    @property
    def poses(self) -> np.ndarray:
        """(B, 3) [x, y, yaw]."""
        return self.state[:, [cd.X, cd.Y, cd.YAW]].copy()

    def reset_envs(self, envs: np.ndarray, rngs: list[np.random.Generator]) -> None:
        """Start new episodes for the env indices ``envs`` (K,), drawing each start from
        ``rngs[i]``: first the lateral offset, then the heading offset (one uniform each)."""
        cfg = self.config
        envs = np.ascontiguousarray(envs, dtype=np.int64)
        h = self._start_heading
        u = np.empty((envs.shape[0], 2))
        for j, i in enumerate(envs):  # only the envs that start over; two draws each
            u[j] = rngs[i].uniform(-1.0, 1.0, size=2)
        lat = cfg.start_lateral_noise * u[:, 0]
        self.set_pose(envs, self._start_xy[0] - lat * math.sin(h),
                      self._start_xy[1] + lat * math.cos(h), h + cfg.start_heading_noise * u[:, 1],
                      cfg.start_speed)

    def set_pose(self, envs: np.ndarray, x: np.ndarray, y: np.ndarray, yaw: np.ndarray,
                 speed_kmh: float = 0.0) -> None:
        """Start new episodes for ``envs`` (K,) with the cars at ``x, y`` (K,) m heading ``yaw``
        (K,) rad, rolling straight at ``speed_kmh``; clears their counters and observes them
        (:meth:`reset_envs` uses it for the start line; tests and scenarios place cars
        anywhere)."""
        envs = np.ascontiguousarray(envs, dtype=np.int64).reshape(-1)
        k = envs.shape[0]
        pose = [np.ascontiguousarray(np.broadcast_to(np.asarray(v, dtype=np.float64), (k,)))
                for v in (x, y, yaw)]
        tr = self.track
        _reset_kernel(self.state, envs, pose[0], pose[1], pose[2], float(speed_kmh) / _KMH,
                      self._fc, self._ic, self._tr, tr.closed, tr.walls, self._grid,
                      self.ray_offsets, self._gear_total, self._p, self._cfg, self.obs)
        self.terminated[envs] = False
        self.truncated[envs] = False
        self.end[envs] = END_NONE

    def step(self, actions: np.ndarray) -> None:
        """Advance every car one control step.

        Args:
            actions: (B, 3) float64, checked finite (:func:`check_actions`); the kernel clips
                them to the bounds.

        The results are left in ``obs``, ``rewards``, ``terminated``, ``truncated`` and
        ``end`` (internal buffers, overwritten by the next step) and the counters.
        """
        tr = self.track
        self._kernel(self.state, actions, self._p, self._gears, self._torque, self._tr,
                     tr.closed, tr.walls, self._grid, self.ray_offsets, self._cfg, self._fc,
                     self._ic, self.obs, self.rewards, self.terminated, self.truncated,
                     self.end)

    def info(self, envs: slice | np.ndarray = slice(None)) -> dict[str, np.ndarray]:
        """Episode facts of the selected envs, each a fresh array (see :class:`RacingEnv`)."""
        st = self.state[envs]
        dist = self._fc[envs, _F_DIST]
        return {
            "distance_raced": dist.copy(),
            "lap": self._ic[envs, _I_LAPS].copy(),
            "collisions": self._ic[envs, _I_COLL].copy(),
            "progress": dist / self.span,
            "speed_kmh": st[:, cd.VX] * _KMH,
            "gear": st[:, cd.GEAR].astype(np.int64),
            "track_pos": self.obs[envs, OBS_TRACK_POS].astype(np.float64),
            "collision": self.end[envs] == END_COLLISION,
            "end": self.end[envs].copy(),
        }

    def info_one(self, i: int) -> dict[str, Any]:
        """The :meth:`info` of env ``i`` as Python scalars (the single env's info)."""
        fc, ic, st = self._fc[i].tolist(), self._ic[i].tolist(), self.state[i].tolist()
        end = int(self.end[i])
        return {
            "distance_raced": fc[_F_DIST], "lap": ic[_I_LAPS], "collisions": ic[_I_COLL],
            "progress": fc[_F_DIST] / self.span, "speed_kmh": st[cd.VX] * _KMH,
            "gear": int(st[cd.GEAR]), "track_pos": float(self.obs[i, OBS_TRACK_POS]),
            "collision": end == END_COLLISION, "end": end,
        }

    def ray_ends(self, envs: slice | np.ndarray = slice(None)) -> np.ndarray:
        """(K, 19, 2) world end points of the range finder rays of the selected envs."""
        st = self.state[envs]
        ang = st[:, cd.YAW, None] - self.ray_offsets[None, :]
        d = self.obs[envs][:, OBS_TRACK].astype(np.float64) * MAX_RANGE
        return np.stack([st[:, cd.X, None] + d * np.cos(ang),
                         st[:, cd.Y, None] + d * np.sin(ang)], axis=-1)


def check_actions(actions: Any, shape: tuple[int, ...]) -> np.ndarray:
    """Validated float64 actions of exactly ``shape`` ((3,) or (B, 3)), as a (B, 3) array.

    Finite values outside the bounds pass through: the step kernel clips them (steer to
    [-1, 1], throttle and brake to [0, 1]).

    Raises:
        ValueError: wrong shape, non-numeric, NaN or inf (never clipped away silently).
    """
    try:
        a = np.asarray(actions, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"Racing-v0: action must be numeric with shape {shape}, "
                         f"got {actions!r}") from None
    if a.shape != shape:
        raise ValueError(f"Racing-v0: action must have shape {shape}, got {a.shape}")
    # Small arrays: a Python check is several times cheaper than the numpy ufunc + reduce.
    finite = all(map(math.isfinite, a.ravel().tolist())) if a.size <= 24 else np.isfinite(a).all()
    if not finite:
        raise ValueError(f"Racing-v0: action contains NaN or inf: {a.ravel()[:9]}")
    return a.reshape(-1, ACT_DIM)


class RacingEnv(gym.Env):
    """A TORCS-like racing car on a walled circuit, observed through TORCS's 29 sensors.

    ## Description
    A rear-wheel-drive racing car (about 370 hp, 1150 kg, top speed about 290 km/h) on a
    TORCS-scale circuit (12 m wide, 0.8-4 km; :mod:`mixgail.envs.tracks`, ``scale="racing"``)
    bounded by walls that stand on the track edges. The physics (:mod:`mixgail.envs.
    car_dynamics`) is a dynamic bicycle model with Pacejka-like saturating tyres on a friction
    circle, load transfer, an engine torque curve with an automatic gearbox, wheel spin and
    lock-up, drag and rolling resistance: a car that enters a corner too fast slides or spins
    (the paper's negative demonstrations). It stands in for TORCS in the paper's first
    experiment; the real TORCS backend is a separate env.

    ## Action Space
    ``Box([-1, 0, 0], [1, 1, 1], (3,), float32)``: steer (+1 = full left: the wheels turn by
    ``car.max_steer`` = 0.366 rad, rate-limited), throttle, brake. Finite values outside the
    bounds are clipped; NaN or inf raise ``ValueError``.

    ## Observation Space
    ``Box((29,), float32)``, the TORCS / SCR sensors in gym_torcs's scaling:

    ======  ===================================================================================
    index   value
    ======  ===================================================================================
    0       ``angle / pi``: track axis direction minus car heading, in [-1, 1] (+ = the track
            turns left of where the car points)
    1-19    track-edge range finders at -90, -80, ..., +90 degrees from the car axis, measured
            clockwise as in SCR (1 = 90 degrees left, 10 = ahead, 19 = 90 degrees right),
            distance to the edge / 200 m, in [0, 1] (1 = nothing within 200 m)
    20      ``trackPos``: signed distance from the centre line over the half width, TORCS's
            sign: +1 on the left edge, -1 on the right edge (clipped to [-2, 2])
    21-23   speed x (forward), y (left), z (vertical, always 0 on these flat tracks) in the
            car frame, km/h / 300 (clipped to [-2, 2])
    24-27   wheel spin rates, TORCS order front-right, front-left, rear-right, rear-left,
            rad/s / 100 (clipped to [-5, 5])
    28      engine rpm / 10000, in [0, 1]
    ======  ===================================================================================

    ## Rewards
    The true reward (for evaluation and experts only, never for the imitation learners) is
    gym_torcs's progress reward per control step, computed on the state after the step:

        r = speed_x cos(angle) - |speed_x sin(angle)| - speed_x |trackPos|

    with ``speed_x`` in **km/h** (not the scaled observation), ``angle`` in radians and
    ``trackPos`` as in the observation. Driving at 200 km/h along the centre line earns 200
    per step (0.05 s).

    ## Starting State
    On the start line (``track.start_s``), pointing along the track, shifted sideways by
    ``U(-1, 1) * start_lateral_noise`` m and turned by ``U(-1, 1) * start_heading_noise`` rad
    (both drawn from ``self.np_random``, lateral first), at ``start_speed`` km/h (default: at
    rest) in the gear the gearbox picks for that speed.

    ## Episode End
    Terminated when a corner of the car's body (``car.length`` x ``car.width``) crosses a track
    edge: that is where the walls stand, so leaving the track and hitting a wall are the same
    event (``info["collision"]``; on an open track also the start wall behind the car); when
    driving backwards: the car points against the track (``cos(angle) < 0``) for
    ``backward_steps`` steps in a row, or falls ``backward_distance`` m behind the furthest
    point it reached; when stalled: slower than ``stall_speed`` km/h for ``stall_steps`` steps
    in a row (also from the start: a car that never drives off ends after ``stall_steps``); and
    when finished: the end of an open track, or ``max_laps`` laps. Truncated at the time limit
    (the registration's ``max_episode_steps`` = 2000 steps = 100 s, or ``max_episode_steps``).

    ## Info
    ``distance_raced`` (m along the centre line), ``lap`` (completed laps), ``collisions``
    (wall hits this episode), ``progress`` (distance raced / the start-to-finish distance,
    i.e. laps on a circuit), ``speed_kmh``, ``gear``, ``track_pos``, ``collision`` (this
    step), ``end`` (0 running, 1 collision, 2 backwards, 3 stall, 4 finished).

    ## Arguments
    ``gymnasium.make("mixgail/Racing-v0", render_mode=None, **config)`` where config is any
    field of :class:`RacingConfig`: ``track`` (name in :data:`~mixgail.envs.tracks.TRACK_NAMES`
    built at the "racing" scale, or a :class:`~mixgail.envs.track.Track`; default ``"oval"``),
    ``track_seed`` (seed of ``track="random"``; None means 0), ``dt`` (control period, 0.05 s),
    ``substeps`` (physics sub-steps per control step, 10), ``start_speed`` (0 km/h),
    ``start_lateral_noise`` (0.5 m), ``start_heading_noise`` (0.02 rad), ``max_laps`` (None),
    ``stall_speed`` (5 km/h), ``stall_steps`` (100), ``backward_steps`` (20),
    ``backward_distance`` (20 m), ``car`` (:class:`~mixgail.envs.car_dynamics.CarParams`).
    Env arguments: ``render_mode`` (None or ``"rgb_array"``: a top view with the range finder
    rays), ``render_size`` ((480, 480)), ``render_view`` (``"track"``: the whole circuit;
    ``"follow"``: a 160 m window around the car), ``max_episode_steps`` (an internal time
    limit; None: rely on the registration's TimeLimit). Invalid values raise ``ValueError``.

    ## Version History
    * v0: initial version.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(self, render_mode: str | None = None,
                 render_size: tuple[int, int] = (480, 480), render_view: str = "track",
                 max_episode_steps: int | None = None, **config: Any):
        check_render_args(render_mode, render_view, self.metadata["render_modes"])
        try:
            self.config = RacingConfig(**config)
        except TypeError as exc:
            raise MixgailError(f"Racing-v0: {exc}") from None
        self.render_mode = render_mode
        self.render_size = (int(render_size[0]), int(render_size[1]))
        self.render_view = render_view
        self.sim = RacingSim(1, self.config, max_episode_steps=max_episode_steps)
        self.track = self.sim.track
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.config.dt)}
        self.observation_space = observation_space()
        self.action_space = action_space()
        self._trail: list[np.ndarray] = []
        self._first = np.zeros(1, dtype=np.int64)

    def _info(self) -> dict[str, Any]:
        return self.sim.info_one(0)

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self.sim.reset_envs(self._first, [self.np_random])
        self._trail = [self.sim.state[0, :2].copy()]
        return self.sim.obs[0].copy(), self._info()

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        self.sim.step(check_actions(action, (ACT_DIM,)))
        if self.render_mode is not None:
            self._trail.append(self.sim.state[0, :2].copy())
        return (self.sim.obs[0].copy(), float(self.sim.rewards[0]), bool(self.sim.terminated[0]),
                bool(self.sim.truncated[0]), self._info())

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("Racing-v0: render() without a render_mode; pass render_mode='rgb_array'")
            return None
        return draw(self.sim, slice(0, 1), self._trail, self.render_size, self.render_view)

    @property
    def config_dict(self) -> dict[str, Any]:
        """The env's parameters as a plain dict (the Track is given by name)."""
        d = {f.name: getattr(self.config, f.name) for f in fields(self.config)}
        if isinstance(d["track"], Track):
            d["track"] = d["track"].name
        return d


def check_render_args(render_mode: str | None, render_view: str, modes: list[str]) -> None:
    """Raise a clear error for an unknown ``render_mode`` or ``render_view``."""
    if render_mode is not None and render_mode not in modes:
        raise MixgailError(f"Racing-v0: unknown render_mode {render_mode!r}; use one of "
                           f"{modes} or None")
    if render_view not in ("track", "follow"):
        raise MixgailError(f"Racing-v0: render_view must be 'track' or 'follow', "
                           f"got {render_view!r}")


def draw(sim: RacingSim, envs: slice, trail: list[np.ndarray], size: tuple[int, int],
         view: str) -> np.ndarray:
    """Top view of ``sim``'s cars ``envs`` (the first in red, with its range finder rays)."""
    from mixgail.envs.render import render_top_view

    poses = sim.poses[envs]
    rays = np.broadcast_to(poses[:, None, :2], (poses.shape[0], len(RANGE_ANGLES_DEG), 2)).copy()
    rays[:1] = sim.ray_ends(slice(envs.start or 0, (envs.start or 0) + 1))
    window = None if view == "track" else (poses[0, 0], poses[0, 1], FOLLOW_SPAN)
    return render_top_view(sim.track, poses, rays=rays, size=size,
                           trail=np.asarray(trail) if len(trail) > 1 else None, view=window,
                           car_size=(sim.car.length, sim.car.width))


FOLLOW_SPAN = 160.0
"""Side of the square window (m) of ``render_view="follow"``."""
