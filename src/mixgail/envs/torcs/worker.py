"""One TORCS process seen as a resettable sub-env: replies parsed, failures turned into
truncations, the process relaunched.

:class:`TorcsWorker` is what both :class:`~mixgail.envs.torcs.env.TorcsEnv` (one worker) and
:class:`~mixgail.envs.torcs.vector.TorcsVectorEnv` (one per core) step. Sending and receiving
are separate calls so that a vector env can send to every worker before it waits for any:
the TORCS processes then simulate in parallel.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mixgail.envs.torcs import protocol as P
from mixgail.envs.torcs.config import TorcsConfig
from mixgail.envs.torcs.install import TorcsPaths
from mixgail.envs.torcs.launch import TorcsFailure, TorcsLaunchError, TorcsProcess

__all__ = ["TorcsWorker", "StepResult", "INFO_RAW", "CURVATURE_KEY"]

INFO_RAW = (
    "x", "y", "z", "yaw", "speed_x", "speed_y", "speed_z", "yaw_rate", "angle", "to_middle",
    "track_width", "track_pos", "dist_from_start", "distance_raced", "rpm", "gear", "damage",
    "fuel", "cur_lap_time", "last_lap_time", "best_lap_time", "sim_time", "seg_id",
    "friction_ahead",
)
"""Raw SI values of the robot copied into ``info`` under the same names (m, rad, m/s, s, ...)."""
CURVATURE_KEY = "curvature_ahead"
"""``info`` key of the (20,) signed track curvature (1/m, + left) every 10 m ahead."""


class StepResult:
    """The parsed outcome of one reply (arrays are the worker's, overwritten next time)."""

    __slots__ = ("obs", "raw", "kind", "end", "events", "steps", "failed")

    def __init__(self, obs: np.ndarray, raw: np.ndarray):
        self.obs = obs
        self.raw = raw
        self.kind = 0
        self.end = P.END_NONE
        self.events = 0
        self.steps = 0
        self.failed = False


class TorcsWorker:
    """A TORCS process plus the episode bookkeeping done in Python.

    Args:
        paths: the installed TORCS and the built robot.
        config: the env parameters.
        category: the track's category folder.
        cpu: CPU to pin the process to (None: no pinning).
        launch_timeout, step_timeout, controller_timeout, spin_us: see
            :class:`~mixgail.envs.torcs.launch.TorcsProcess`.
        launch_attempts: launches tried before a launch error is raised.
        track_dump: ask the robot to write the track's segment table here.
    """

    def __init__(self, paths: TorcsPaths, config: TorcsConfig, category: str,
                 cpu: int | None = None, launch_timeout: float = 10.0,
                 step_timeout: float = 30.0, controller_timeout: float = 3600.0,
                 launch_attempts: int = 3, track_dump: str | None = None,
                 spin_us: float = 0.0):
        self.config = config
        self.process = TorcsProcess(paths, config, category, cpu=cpu,
                                    launch_timeout=launch_timeout, step_timeout=step_timeout,
                                    controller_timeout=controller_timeout, track_dump=track_dump,
                                    spin_us=spin_us)
        self.launch_attempts = int(launch_attempts)
        self.hello: P.Hello | None = None
        self.failures = 0
        """TORCS processes lost mid-episode (each relaunched)."""
        self.collisions = 0
        """Wall contacts in the current episode."""
        self._needs_launch = True
        self._obs = np.zeros(P.OBS_DIM, dtype=np.float32)
        self._raw = np.zeros(0)
        self.result = StepResult(self._obs, self._raw)
        self._idx: dict[str, int] = {}

    # ------------------------------------------------------------------ launch
    def spawn(self) -> None:
        """Start a fresh TORCS process (without waiting for it)."""
        self.process.spawn()

    def wait_ready(self) -> None:
        """Wait for the process started by :meth:`spawn`; retries a failed launch.

        Raises:
            TorcsLaunchError: ``launch_attempts`` launches failed.
        """
        error: TorcsLaunchError | None = None
        for attempt in range(self.launch_attempts):
            try:
                if attempt > 0 or self.process.proc is None:
                    self.process.spawn()
                self._set_hello(self.process.wait_hello())
                self._needs_launch = False
                return
            except TorcsLaunchError as exc:
                error = exc
        assert error is not None
        raise error

    def _set_hello(self, hello: P.Hello) -> None:
        if self.hello is None or hello.raw_names != self.hello.raw_names:
            self._raw = np.zeros(len(hello.raw_names))
            self.result = StepResult(self._obs, self._raw)
            self._idx = {n: i for i, n in enumerate(hello.raw_names)}
            self._info_idx = [(n, self._idx[n]) for n in INFO_RAW]
            curv = [i for n, i in self._idx.items() if n.startswith("curv_")]
            self._curv = slice(min(curv), max(curv) + 1)
            self._i_reward = self._idx["reward"]
            self._i_dist = self._idx["distance_raced"]
            self._i_speed = self._idx["speed_x"]
        self.hello = hello

    @property
    def needs_launch(self) -> bool:
        """Whether the next reset must start a new process first."""
        return self._needs_launch or not self.process.alive

    # ------------------------------------------------------------------ lockstep
    def send_reset(self, rng: np.random.Generator) -> None:
        """Ask for a new episode with a start pose drawn from ``rng`` (lateral, heading and
        distance noise: three uniform draws, in that order, on every reset)."""
        cfg = self.config
        u = rng.uniform(-1.0, 1.0, size=3)
        distance = math.nan if cfg.start_distance is None else float(cfg.start_distance)
        lateral = cfg.start_lateral + cfg.start_lateral_noise * float(u[0])
        heading = cfg.start_heading + cfg.start_heading_noise * float(u[1])
        offset = cfg.start_distance_noise * float(u[2])
        self.collisions = 0
        self.process.send(P.pack_reset(distance, lateral, heading, offset))

    def send_step(self, steer: float, throttle: float, brake: float) -> None:
        """Send one action (the robot clips it to the bounds)."""
        self.process.send(P.pack_step(steer, throttle, brake))

    def recv(self) -> StepResult:
        """Receive and parse one reply into :attr:`result`.

        Raises:
            TorcsFailure: the process died or went silent.
        """
        view = self.process.recv()
        r = self.result
        r.kind, r.end, r.events, r.steps = P.REPLY_HEADER.unpack_from(view)
        self._obs[:] = np.frombuffer(view, np.float32, P.OBS_DIM, P.OBS_OFFSET)
        self._raw[:] = np.frombuffer(view, np.float64, self._raw.shape[0], P.RAW_OFFSET)
        r.failed = False
        if r.events & P.EV_WALL:
            self.collisions += 1
        return r

    def fail(self) -> StepResult:
        """Turn a lost process into the end of the episode: the last observation stands,
        ``end`` is ``END_FAILURE`` and the next reset relaunches."""
        self.failures += 1
        self.process.kill()
        self._needs_launch = True
        r = self.result
        r.end = P.END_FAILURE
        r.events = 0
        r.failed = True
        self._raw[self._i_reward] = 0.0
        return r

    def step(self, steer: float, throttle: float, brake: float) -> StepResult:
        """Send an action and wait for its reply; a lost process becomes :meth:`fail`."""
        try:
            self.send_step(steer, throttle, brake)
            return self.recv()
        except TorcsFailure:
            return self.fail()

    def reset(self, rng: np.random.Generator) -> StepResult:
        """Start a new episode (relaunching first if needed) and return its first reply.

        Raises:
            TorcsLaunchError: TORCS cannot be started.
        """
        for _ in range(self.launch_attempts):
            if self.needs_launch:
                self.process.spawn()
                self.wait_ready()
            try:
                self.send_reset(rng)
                return self._recv_first()
            except TorcsFailure:
                self.process.kill()
                self._needs_launch = True
        raise TorcsLaunchError("TORCS kept dying during reset"
                               + self.process._log_tail())

    def _recv_first(self) -> StepResult:
        """The reply to a RESET; a TORCS end of the old episode may come first."""
        r = self.recv()
        while r.kind != P.KIND_FIRST:  # e.g. a late report of a car TORCS removed
            self.process.send(P.pack_reset(math.nan, 0.0, 0.0))
            r = self.recv()
        self.collisions = 0
        return r

    def close(self) -> None:
        """Stop the process and remove its worker folder."""
        self.process.close()

    # ------------------------------------------------------------------ info
    @property
    def reward(self) -> float:
        """The true reward of the last reply."""
        return float(self._raw[self._i_reward])

    def info(self) -> dict[str, Any]:
        """The single env's info dict for the last reply (Python scalars)."""
        raw = self._raw.tolist()
        r = self.result
        length = self.hello.length if self.hello else 1.0
        info: dict[str, Any] = {name: raw[i] for name, i in self._info_idx}
        dist = raw[self._i_dist]
        info["distance_raced"] = dist
        info["progress"] = dist / length
        info["lap"] = int(max(dist, 0.0) // length)
        info["speed_kmh"] = raw[self._i_speed] * 3.6
        info["gear"] = int(info["gear"])
        info["seg_id"] = int(info["seg_id"])
        info["wall_contact"] = bool(r.events & P.EV_WALL)
        info["car_contact"] = bool(r.events & P.EV_CAR)
        info["offtrack"] = bool(r.events & P.EV_OFFTRACK)
        info["collision"] = r.end in (P.END_WALL, P.END_OFFTRACK)
        info["collisions"] = self.collisions
        info["end"] = int(r.end)
        info["torcs_failure"] = r.failed
        info[CURVATURE_KEY] = self._raw[self._curv].copy()
        return info
