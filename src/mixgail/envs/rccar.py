"""``mixgail/RCCar-v0``: the paper's RC car corridor, simulated.

Three layers, so that the single env and the batched env share one simulation:

* :class:`RCCarConfig`: every parameter, validated (a bad value is a ``ValueError``).
* :class:`RCCarSim`: the batch simulation core, state arrays of shape (B,) stepped by one
  fused numba kernel (dynamics, projection onto the centre line, collision, LiDAR).
* :class:`RCCarEnv`: the Gymnasium env, a batch of one with its own ``np_random``.
  :class:`mixgail.envs.rccar_vector.RCCarVectorEnv` is the batch of B.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any, ClassVar

import gymnasium as gym
import numba as nb
import numpy as np
from gymnasium import spaces

from mixgail.envs.raycast import nearest_wall_point, numba_parallel, ray_distance
from mixgail.envs.rccar_dynamics import drive_arc, steer_servo
from mixgail.envs.render import render_top_view
from mixgail.envs.track import Track, project_point
from mixgail.envs.tracks import make_track
from mixgail.errors import MixgailError

__all__ = ["RCCarConfig", "RCCarEnv", "RCCarSim", "resolve_track"]


@dataclass(frozen=True)
class RCCarConfig:
    """Parameters of ``mixgail/RCCar-v0`` (SI units: metres, seconds, radians)."""

    track: str | Track = "corridor"
    """A built-in track name (built at the "rc" scale) or a Track."""
    track_seed: int | None = None
    """Seed of a ``track="random"`` circuit (None: seed 0, so every env draws the same one)."""
    speed: float = 1.5
    """Constant forward speed, m/s."""
    dt: float = 0.1
    """Control period, s (10 Hz, a typical LiDAR rate)."""
    wheelbase: float = 0.26
    """Distance between the axles, m."""
    max_steer: float = 0.45
    """Steering angle at action +-1, rad."""
    max_steer_rate: float = 4.0
    """Steering servo speed limit, rad/s."""
    car_radius: float = 0.18
    """Radius of the car's circular footprint for wall contact, m."""
    num_rays: int = 20
    """Number of LiDAR ranges."""
    fan_angle: float = math.pi
    """Angular width of the forward LiDAR fan, rad (rays evenly spaced, right to left)."""
    max_range: float = 5.0
    """LiDAR range, m; ranges are divided by it."""
    start_lateral_noise: float = 0.1
    """Start position: uniform lateral offset in +-this, m."""
    start_heading_noise: float = 0.1
    """Start heading: uniform offset from the track direction in +-this, rad."""
    lidar_noise: float = 0.0
    """Std of the noise on each normalised LiDAR range, every step (a real LiDAR's jitter)."""
    steer_noise: float = 0.0
    """Std of the actuation noise on the steering angle, every step, rad (servo slop)."""
    steer_bias: float = 0.0
    """Servo trim error: each episode's steering angle is offset by a uniform draw in
    +-this, rad (a real car never steers exactly straight at command 0)."""

    def __post_init__(self) -> None:
        def positive(name: str) -> None:
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise MixgailError(f"RCCar-v0: {name} must be a finite number > 0, got {v!r}")

        for name in ("speed", "dt", "wheelbase", "max_steer", "max_steer_rate", "car_radius",
                     "fan_angle", "max_range"):
            positive(name)
        for name in ("start_lateral_noise", "start_heading_noise", "lidar_noise", "steer_noise",
                     "steer_bias"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise MixgailError(f"RCCar-v0: {name} must be a finite number >= 0, got {v!r}")
        if self.max_steer >= math.pi / 2:
            raise MixgailError(f"RCCar-v0: max_steer must be < pi/2, got {self.max_steer}")
        if self.fan_angle > 2 * math.pi:
            raise MixgailError(f"RCCar-v0: fan_angle must be <= 2*pi, got {self.fan_angle}")
        if not (isinstance(self.num_rays, (int, np.integer)) and self.num_rays >= 1):
            raise MixgailError(f"RCCar-v0: num_rays must be an int >= 1, got {self.num_rays!r}")
        if self.speed * self.dt > 2 * self.car_radius:
            # Between two samples the footprint must not jump over a wall.
            raise MixgailError(
                f"RCCar-v0: speed * dt = {self.speed * self.dt:.3f} m exceeds the car's "
                f"diameter {2 * self.car_radius:.3f} m (it could pass through a wall)"
            )
        if not isinstance(self.track, (str, Track)):
            raise MixgailError(f"RCCar-v0: track must be a name or a Track, got {self.track!r}")


def resolve_track(track: str | Track, seed: int | None, scale: str) -> Track:
    """A Track from a name (built at ``scale``) or a Track passed through."""
    if isinstance(track, Track):
        return track
    return make_track(track, seed=0 if seed is None else seed, scale=scale)


# ----------------------------------------------------------------------- kernels
# A numba call costs about 0.1 us per argument, which matters for a single env (<= 30 us a
# step): scalars travel packed in one float64 vector and the per-env state in three
# row-stacked arrays. These are the slots.
(_P_SPEED, _P_WB, _P_STEER, _P_RATE, _P_DT, _P_RADIUS, _P_RANGE, _P_SPAN, _P_LEN, _P_CLOSED,
 _P_CELL, _P_NX, _P_NY, _P_LIDAR_NOISE, _P_STEER_NOISE) = range(15)
(_F_X, _F_Y, _F_YAW, _F_STEER, _F_S, _F_TRAVEL, _F_PROGRESS, _F_WALLDIST, _F_REWARD,
 _F_BIAS) = range(10)
_I_IDX, _I_WALL, _I_ELAPSED, _I_KEY = range(4)


# Sensor and actuation noise is counter-based: a hash of (the episode's key, step, channel)
# instead of a stateful RNG, so a sub-env's noise depends only on its own episode key, drawn
# at reset from its own np_random. Batched and single envs therefore see identical noise, and
# the numba kernel needs no RNG state.
@nb.njit(cache=True, inline="always")
def _mix64(z):
    """splitmix64's finaliser: a bijective 64-bit hash (uint64 -> uint64)."""
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


@nb.njit(cache=True, inline="always")
def _noise(key, step, channel):
    """A standard-normal-like draw for (key, step, channel): the Irwin-Hall sum of the four
    16-bit quarters of one hash, centred and scaled to unit variance (tails cut at +-3.5)."""
    h = _mix64(np.uint64(key) ^ _mix64(np.uint64(step) * np.uint64(0x9E3779B97F4A7C15)
                                       + np.uint64(channel)))
    total = 0.0
    for q in range(4):
        total += float((h >> np.uint64(16 * q)) & np.uint64(0xFFFF)) / 65535.0
    return (total - 2.0) * 1.7320508075688772  # sqrt(12 / 4)
_B_COLLISION, _B_TERMINATED = range(2)


@nb.njit(cache=True)
def _sense(i, prm, centre, seg_vec, seg_len, s_pts, walls, g_origin, g_start, g_items,
           wall_number, ray_offsets, f, n, obs, hint):
    """Project env i onto the centre line, find its nearest wall, cast its LiDAR rays.

    Writes the arc length, segment, nearest-wall distance and number, and obs row i.
    """
    closed = prm[_P_CLOSED] != 0.0
    cell = prm[_P_CELL]
    nx = int(prm[_P_NX])
    ny = int(prm[_P_NY])
    x = f[_F_X, i]
    y = f[_F_Y, i]
    s, _lat, k = project_point(centre, seg_vec, seg_len, s_pts, closed, x, y, hint)
    f[_F_S, i] = s
    n[_I_IDX, i] = k
    d, w = nearest_wall_point(walls, g_origin, cell, nx, ny, g_start, g_items, x, y)
    f[_F_WALLDIST, i] = d
    n[_I_WALL, i] = wall_number[w] if w >= 0 else -1
    rng = prm[_P_RANGE]
    yaw = f[_F_YAW, i]
    sigma = prm[_P_LIDAR_NOISE]
    for r in range(ray_offsets.shape[0]):
        dist = ray_distance(walls, g_origin, cell, nx, ny, g_start, g_items, x, y,
                            yaw + ray_offsets[r], rng)
        v = dist / rng
        if sigma > 0.0:
            v = min(max(v + sigma * _noise(n[_I_KEY, i], n[_I_ELAPSED, i], r), 0.0), 1.0)
        obs[i, r] = v


@nb.njit(cache=True)
def _step_one(i, prm, centre, seg_vec, seg_len, s_pts, walls, g_origin, g_start, g_items,
              wall_number, ray_offsets, actions, f, n, b, obs):
    steer = steer_servo(f[_F_STEER, i], actions[i], prm[_P_STEER], prm[_P_RATE] * prm[_P_DT])
    # The wheels turn by the servo angle plus the episode's trim error and this step's slop;
    # the servo state itself stays noise-free (the noise does not accumulate).
    wheels = steer + f[_F_BIAS, i]
    if prm[_P_STEER_NOISE] > 0.0:
        wheels += prm[_P_STEER_NOISE] * _noise(n[_I_KEY, i], n[_I_ELAPSED, i], 1000)
    wheels = min(max(wheels, -prm[_P_STEER]), prm[_P_STEER])
    x, y, yaw = drive_arc(f[_F_X, i], f[_F_Y, i], f[_F_YAW, i], wheels, prm[_P_SPEED],
                          prm[_P_WB], prm[_P_DT])
    n[_I_ELAPSED, i] += 1
    f[_F_STEER, i] = steer
    f[_F_X, i] = x
    f[_F_Y, i] = y
    f[_F_YAW, i] = yaw
    s_old = f[_F_S, i]
    _sense(i, prm, centre, seg_vec, seg_len, s_pts, walls, g_origin, g_start, g_items,
           wall_number, ray_offsets, f, n, obs, n[_I_IDX, i])
    ds = f[_F_S, i] - s_old
    if prm[_P_CLOSED] != 0.0:  # crossing the start line jumps s by one lap
        half = 0.5 * prm[_P_LEN]
        if ds > half:
            ds -= prm[_P_LEN]
        elif ds < -half:
            ds += prm[_P_LEN]
    travel = f[_F_TRAVEL, i] + ds
    f[_F_TRAVEL, i] = travel
    # Progress is clipped to [0, 1] and the reward is its increment: a full run sums to 1.
    p = min(max(travel / prm[_P_SPAN], 0.0), 1.0)
    f[_F_REWARD, i] = p - f[_F_PROGRESS, i]
    f[_F_PROGRESS, i] = p
    hit = f[_F_WALLDIST, i] <= prm[_P_RADIUS]
    b[_B_COLLISION, i] = hit
    b[_B_TERMINATED, i] = hit or p >= 1.0


@nb.njit(cache=True)
def _step_serial(prm, centre, seg_vec, seg_len, s_pts, walls, g_origin, g_start, g_items,
                 wall_number, ray_offsets, actions, f, n, b, obs):
    for i in range(actions.shape[0]):
        _step_one(i, prm, centre, seg_vec, seg_len, s_pts, walls, g_origin, g_start, g_items,
                  wall_number, ray_offsets, actions, f, n, b, obs)


@nb.njit(cache=True, parallel=True)
def _step_parallel(prm, centre, seg_vec, seg_len, s_pts, walls, g_origin, g_start, g_items,
                   wall_number, ray_offsets, actions, f, n, b, obs):
    for i in nb.prange(actions.shape[0]):
        _step_one(i, prm, centre, seg_vec, seg_len, s_pts, walls, g_origin, g_start, g_items,
                  wall_number, ray_offsets, actions, f, n, b, obs)


@nb.njit(cache=True)
def _sense_reset(envs, prm, centre, seg_vec, seg_len, s_pts, walls, g_origin, g_start,
                 g_items, wall_number, ray_offsets, f, n, b, obs):
    for j in range(envs.shape[0]):
        i = envs[j]
        # A fresh start: global projection (no previous segment to start from).
        _sense(i, prm, centre, seg_vec, seg_len, s_pts, walls, g_origin, g_start, g_items,
               wall_number, ray_offsets, f, n, obs, -1)
        b[_B_COLLISION, i] = f[_F_WALLDIST, i] <= prm[_P_RADIUS]
        b[_B_TERMINATED, i] = False


# ------------------------------------------------------------------ simulation
class RCCarSim:
    """B RC cars on one track, stepped together.

    State arrays (all shape (B,), views into packed buffers): ``x, y, yaw, steer`` (pose
    and steering angle, float64), ``s`` (arc length of the projection), ``travel`` (arc
    distance covered since the episode's start, unwrapped over laps), ``progress`` (travel
    over the start-to-finish distance, clipped to [0, 1]), ``wall_dist`` (m), ``idx``
    (centre segment, int64), ``wall`` (number of the nearest wall), ``elapsed`` (steps in
    the episode), ``collision`` (bool). ``obs`` (B, num_rays) float32 holds the normalised
    LiDAR ranges of the current state.
    """

    _PARALLEL_MIN_ENVS = 128  # below this the thread hand-off costs more than it saves

    def __init__(self, num_envs: int, config: RCCarConfig):
        if not (isinstance(num_envs, (int, np.integer)) and num_envs >= 1):
            raise MixgailError(f"num_envs must be an int >= 1, got {num_envs!r}")
        self.config = config
        self.track = resolve_track(config.track, config.track_seed, scale="rc")
        tr = self.track
        if config.car_radius + config.start_lateral_noise >= float(tr.half_width.min()):
            raise MixgailError(
                f"RCCar-v0: car_radius + start_lateral_noise = "
                f"{config.car_radius + config.start_lateral_noise:.3f} m does not fit in the "
                f"track's half width {float(tr.half_width.min()):.3f} m"
            )
        self.num_envs = b = int(num_envs)
        self.span = tr.length - tr.start_s  # start-to-finish distance (one lap if closed)
        g = tr.grid
        prm = np.zeros(15)
        prm[[_P_SPEED, _P_WB, _P_STEER, _P_RATE, _P_DT, _P_RADIUS, _P_RANGE]] = [
            config.speed, config.wheelbase, config.max_steer, config.max_steer_rate, config.dt,
            config.car_radius, config.max_range]
        prm[[_P_SPAN, _P_LEN, _P_CLOSED, _P_CELL, _P_NX, _P_NY]] = [
            self.span, tr.length, float(tr.closed), g.cell, g.nx, g.ny]
        prm[[_P_LIDAR_NOISE, _P_STEER_NOISE]] = [config.lidar_noise, config.steer_noise]
        self._prm = prm
        n = config.num_rays
        self.ray_offsets = (np.zeros(1) if n == 1 else
                            np.linspace(-0.5 * config.fan_angle, 0.5 * config.fan_angle, n))
        self._geom = (tr.centre, tr.seg_vec, tr.seg_len, tr.s, tr.walls, g.origin, g.start,
                      g.items, tr.wall_index, self.ray_offsets)
        self._f = np.zeros((10, b))
        self._n = np.zeros((4, b), dtype=np.int64)
        self._b = np.zeros((2, b), dtype=bool)
        self.obs = np.zeros((b, n), dtype=np.float32)
        (self.x, self.y, self.yaw, self.steer, self.s, self.travel, self.progress,
         self.wall_dist, self._rewards, self.steer_bias) = self._f
        self.idx, self.wall, self.elapsed, self.noise_key = self._n
        self.collision, self._terminated = self._b
        # Threads only on request: on a busy machine (or next to torch's own threads) the
        # parallel kernel's hand-off costs more than it saves (see bench/env_speed.py).
        parallel = numba_parallel() and b >= self._PARALLEL_MIN_ENVS
        self._kernel = _step_parallel if parallel else _step_serial
        # Start pose: on the centre line at start_s, facing along the track.
        self._start_xy = tr.point_at(tr.start_s)[0]
        self._start_heading = float(tr.heading_at(tr.start_s)[0])

    @property
    def poses(self) -> np.ndarray:
        """(B, 3) [x, y, yaw]."""
        return self._f[[_F_X, _F_Y, _F_YAW]].T.copy()

    def reset_envs(self, envs: np.ndarray, rngs: list[np.random.Generator]) -> None:
        """Start new episodes for the env indices ``envs`` (K,), drawing each start from
        ``rngs[i]``: one call of three uniforms (lateral offset, heading offset, steering trim)
        and then the episode's noise key."""
        cfg = self.config
        envs = np.asarray(envs, dtype=np.int64)
        h = self._start_heading
        nx, ny = -math.sin(h), math.cos(h)
        for i in envs:  # only the envs that start over; three draws each
            u = rngs[i].uniform(-1.0, 1.0, size=3)
            lat = cfg.start_lateral_noise * u[0]
            self.x[i] = self._start_xy[0] + lat * nx
            self.y[i] = self._start_xy[1] + lat * ny
            self.yaw[i] = h + cfg.start_heading_noise * u[1]
            self.steer_bias[i] = cfg.steer_bias * u[2]
            # The key of this episode's sensor / actuation noise (see _noise).
            self.noise_key[i] = int(rngs[i].integers(0, 2**63 - 1))
        self.steer[envs] = 0.0
        self.travel[envs] = 0.0
        self.progress[envs] = 0.0
        self.elapsed[envs] = 0
        _sense_reset(envs, self._prm, *self._geom, self._f, self._n, self._b, self.obs)

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Advance every car one control period.

        Args:
            actions: (B,) float64 steering commands, already checked finite and clipped to
                [-1, 1].

        Returns:
            rewards (B,) float64 (progress gained) and terminated (B,) bool (wall contact or
            finish); both are internal buffers, overwritten by the next step. ``obs`` and
            the info arrays hold the new state.
        """
        self._kernel(self._prm, *self._geom, actions, self._f, self._n, self._b, self.obs)
        return self._rewards, self._terminated

    def ray_ends(self, envs: slice | np.ndarray = slice(None)) -> np.ndarray:
        """(K, R, 2) world end points of the LiDAR rays of the selected envs."""
        dist = self.obs[envs].astype(np.float64) * self.config.max_range
        ang = self.yaw[envs][:, None] + self.ray_offsets[None, :]
        return np.stack([self.x[envs][:, None] + dist * np.cos(ang),
                         self.y[envs][:, None] + dist * np.sin(ang)], axis=-1)


def check_actions(actions: Any, shape: tuple[int, ...]) -> np.ndarray:
    """Validated float64 actions of exactly ``shape``, clipped to [-1, 1].

    Raises:
        ValueError: wrong shape, non-numeric, NaN or inf (never clipped away silently).
    """
    if shape == (1,) and type(actions) is np.ndarray and actions.shape == (1,):
        # The single env's common case, without numpy's per-call overheads (~5 us).
        try:
            v = float(actions[0])
        except (TypeError, ValueError):
            raise ValueError(f"action must be numeric with shape {shape}, got {actions!r}") from None
        if not math.isfinite(v):
            raise ValueError(f"action contains NaN or inf: {actions}")
        return np.array([min(max(v, -1.0), 1.0)])
    try:
        a = np.asarray(actions, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"action must be numeric with shape {shape}, got {actions!r}") from None
    if a.shape != shape:
        raise ValueError(f"action must have shape {shape}, got {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"action contains NaN or inf: {a.ravel()[:8]}")
    return np.clip(a, -1.0, 1.0)


# ----------------------------------------------------------------------- the env
class RCCarEnv(gym.Env[np.ndarray, np.ndarray]):
    """An RC car at constant speed in a walled corridor, steered from LiDAR ranges.

    ## Description
    The simulated version of the paper's RC car experiment: a 1/10-scale car drives at
    constant speed through a circuit bounded by walls, steering from a 2-D LiDAR. The walls
    are numbered along the circuit (every ``panel_length`` = 1 m on the "rc" tracks), as the
    paper numbered its temporary walls, and the number of the wall nearest the car measures
    how far it got. The default track, ``"corridor"``, is an open course (start to finish,
    45 m) with right-angle turns and a U-turn; any built-in track can be chosen (closed
    circuits count one lap as the finish).

    The car is a kinematic bicycle (:mod:`mixgail.envs.rccar_dynamics`): the steering servo
    moves towards the commanded angle with a rate limit, then the car drives on the exact
    arc for that angle.

    ## Action Space
    ``Box(-1, 1, (1,), float32)``: the steering command; +1 is full left
    (``max_steer`` radians). Finite values outside [-1, 1] are clipped; NaN, inf or a wrong
    shape raise ``ValueError``.

    ## Observation Space
    ``Box(0, 1, (num_rays,), float32)``: LiDAR ranges divided by ``max_range``, for rays
    evenly spread over a forward fan of ``fan_angle`` radians centred on the heading,
    ordered from the rightmost ray to the leftmost. A ray that hits nothing within range
    reads 1. Ranges are exact ray/wall-segment intersections from the car's centre.

    ## Rewards
    The true reward (for evaluation only; imitation learners never see it) is the progress
    gained in the step: ``progress_t - progress_{t-1}``, with ``progress`` the arc distance
    covered since the start divided by the start-to-finish distance, clipped to [0, 1]. A
    complete run therefore sums to 1.0 and a crash halfway to about 0.5.

    ## Starting State
    On the centre line at the track's start, offset sideways by a uniform draw in
    ``+-start_lateral_noise`` m and turned by a uniform draw in ``+-start_heading_noise``
    rad, both from ``self.np_random`` (lateral first, then heading, then the steering trim,
    then the episode's noise key); steering angle 0.

    ## Episode End
    Terminated when the car's circular footprint (radius ``car_radius``) touches a wall
    (``info["collision"]`` is True) or when it reaches the finish (progress 1). Truncated by
    the registration's time limit, ``max_episode_steps=1000`` (100 s at the default
    ``dt``; the corridor takes about 300 steps).

    ``info`` (every step and reset): ``wall_index`` (int, number of the nearest wall),
    ``progress`` (float, 0..1), ``collision`` (bool).

    ## Arguments
    ``gymnasium.make("mixgail/RCCar-v0", render_mode=None, **config)`` where config is any
    field of :class:`RCCarConfig`: ``track`` (name or Track; names build at the "rc"
    scale), ``track_seed``, ``speed`` (1.5 m/s), ``dt`` (0.1 s), ``wheelbase`` (0.26 m),
    ``max_steer`` (0.45 rad), ``max_steer_rate`` (4 rad/s), ``car_radius`` (0.18 m),
    ``num_rays`` (20), ``fan_angle`` (pi), ``max_range`` (5 m), ``start_lateral_noise``
    (0.1 m), ``start_heading_noise`` (0.1 rad), and the real-car imperfections, all off by
    default: ``lidar_noise`` (std on each normalised range, per step), ``steer_noise`` (std
    of the wheel angle's slop, rad, per step) and ``steer_bias`` (per-episode servo trim
    error, uniform in +-this rad). The noise is a counter-based hash of a per-episode key
    drawn from ``np_random``, so batched and single envs see the same noise.
    ``render_mode="rgb_array"`` draws a top view
    (``render_size``, default (400, 400)). Invalid values raise ``ValueError``.

    ## Version History
    * v0: initial version.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, render_mode: str | None = None,
                 render_size: tuple[int, int] = (400, 400), **config: Any):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise MixgailError(
                f"RCCar-v0: unknown render_mode {render_mode!r}; use one of "
                f"{self.metadata['render_modes']} or None"
            )
        try:
            self.config = RCCarConfig(**config)
        except TypeError as exc:
            raise MixgailError(f"RCCar-v0: {exc}") from None
        self.render_mode = render_mode
        self.render_size = tuple(render_size)
        self.sim = RCCarSim(1, self.config)
        self.track = self.sim.track
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.config.dt)}
        n = self.config.num_rays
        self.observation_space = spaces.Box(0.0, 1.0, shape=(n,), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self._trail: list[np.ndarray] = []
        self._rng_list: list[np.random.Generator] = []

    def _info(self) -> dict[str, Any]:
        sim = self.sim
        return {"wall_index": int(sim.wall[0]), "progress": float(sim.progress[0]),
                "collision": bool(sim.collision[0])}

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self.sim.reset_envs(np.zeros(1, dtype=np.int64), [self.np_random])
        self._trail = [np.array([self.sim.x[0], self.sim.y[0]])]
        return self.sim.obs[0].copy(), self._info()

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        a = check_actions(action, (1,))
        rewards, terminated = self.sim.step(a)
        if self.render_mode is not None:
            self._trail.append(np.array([self.sim.x[0], self.sim.y[0]]))
        return (self.sim.obs[0].copy(), float(rewards[0]), bool(terminated[0]), False,
                self._info())

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("RCCar-v0: render() without a render_mode; pass render_mode='rgb_array'")
            return None
        return render_top_view(self.track, self.sim.poses, rays=self.sim.ray_ends(),
                               size=self.render_size, trail=np.asarray(self._trail))

    @property
    def config_dict(self) -> dict[str, Any]:
        """The env's parameters as a plain dict (the Track is given by name)."""
        d = {f.name: getattr(self.config, f.name) for f in fields(self.config)}
        if isinstance(d["track"], Track):
            d["track"] = d["track"].name
        return d
