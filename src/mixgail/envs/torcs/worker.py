"""One TORCS process seen as a resettable sub-env: replies parsed, failures turned into
truncations, the process relaunched.

:class:`TorcsWorker` is what both :class:`~mixgail.envs.torcs.env.TorcsEnv` (one worker) and
:class:`~mixgail.envs.torcs.vector.TorcsVectorEnv` (one per core) step. Sending and receiving
are separate calls so that a vector env can send to every worker before it waits for any:
the TORCS processes then simulate in parallel.
"""

from __future__ import annotations

import math
import struct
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


def info_builder(raw_names: tuple[str, ...]) -> Any:
    """``build(reply, events, end, collisions, failed, length, curvature) -> (info, reward)``:
    the single env's info dict and the true reward of a reply (the bytes, laid out for the
    hello's ``raw_names``), given its event bits and end, the episode's wall contacts, whether
    the process was lost, the track length and the curvature array.

    Compiled once per hello: one ``struct`` unpack of just the raw values used (Python floats,
    as ``tolist()`` gives), a copy of a dict that already has every key (no resizing while
    it fills; a 35-entry dict display or ``dict(zip(...))`` costs twice as much) and one store
    per entry. The info dict was most of the env's per-step Python work (docs/torcs.md,
    Benchmarks). Keys, order and values as in :class:`~mixgail.envs.torcs.env.TorcsEnv`'s Info
    section."""
    index = {n: i for i, n in enumerate(raw_names)}
    wanted = sorted({index[n] for n in INFO_RAW} | {index["reward"]})
    local = {i: f"v{i}" for i in wanted}
    fmt = "<" + "".join("d" if i in local else "8x" for i in range(max(wanted) + 1))
    ints = {"gear", "seg_id"}  # sent as float64, given as int
    items = [(name, f"int({local[index[name]]})" if name in ints else local[index[name]])
             for name in INFO_RAW]
    dist = local[index["distance_raced"]]
    items += [
        ("progress", f"{dist} / length"),
        ("lap", f"int(max({dist}, 0.0) // length)"),
        ("speed_kmh", f"{local[index['speed_x']]} * 3.6"),
        ("wall_contact", f"(events & {P.EV_WALL}) != 0"),
        ("car_contact", f"(events & {P.EV_CAR}) != 0"),
        ("offtrack", f"(events & {P.EV_OFFTRACK}) != 0"),
        ("collision", f"end == {P.END_WALL} or end == {P.END_OFFTRACK}"),
        ("collisions", "collisions"),
        ("end", "end"),
        ("torcs_failure", "failed"),
        (CURVATURE_KEY, "curvature"),
    ]
    source = ("def build(reply, events, end, collisions, failed, length, curvature):\n"
              f"    {', '.join(local[i] for i in wanted)}, = unpack_from(reply, {P.RAW_OFFSET})\n"
              "    info = template.copy()\n"
              + "".join(f"    info[{key!r}] = {value}\n" for key, value in items)
              + f"    return info, {local[index['reward']]}\n")
    namespace: dict[str, Any] = {"unpack_from": struct.Struct(fmt).unpack_from,
                                 "template": dict.fromkeys(key for key, _ in items)}
    exec(compile(source, "<mixgail.envs.torcs.worker.info_builder>", "exec"), namespace)
    return namespace["build"]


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
        self._set_buffer(0)
        self._idx: dict[str, int] = {}
        self._length = 1.0
        self._cmd = bytearray(P.pack_step(0.0, 0.0, 0.0))
        """The STEP command, its action rewritten in place by :meth:`send_step`."""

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

    def _set_buffer(self, num_raw: int) -> None:
        """A zeroed reply buffer with ``num_raw`` raw values; ``_obs`` and ``_raw`` are views
        of it, so that :meth:`recv` parses a reply with one copy of its bytes."""
        self._buf = bytearray(P.RAW_OFFSET + 8 * num_raw)
        self._obs = np.frombuffer(self._buf, np.float32, P.OBS_DIM, P.OBS_OFFSET)
        self._raw = np.frombuffer(self._buf, np.float64, num_raw, P.RAW_OFFSET)
        self.result = StepResult(self._obs, self._raw)

    def _set_hello(self, hello: P.Hello) -> None:
        if self.hello is None or hello.raw_names != self.hello.raw_names:
            self._set_buffer(len(hello.raw_names))
            self._idx = {n: i for i, n in enumerate(hello.raw_names)}
            self._info_idx = [(n, self._idx[n]) for n in INFO_RAW]
            self._build_info = info_builder(hello.raw_names)
            curv = [i for n, i in self._idx.items() if n.startswith("curv_")]
            self._curv = slice(min(curv), max(curv) + 1)
            self._curv_view = self._raw[self._curv]
            self._i_reward = self._idx["reward"]
            self._i_dist = self._idx["distance_raced"]
            self._i_speed = self._idx["speed_x"]
        self.hello = hello
        self._length = hello.length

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
        cmd = self._cmd
        P.STEP_ACTION.pack_into(cmd, P.STEP_ACTION_OFFSET, steer, throttle, brake)
        self.process.send(cmd)

    def recv(self) -> StepResult:
        """Receive and parse one reply into :attr:`result`.

        Raises:
            TorcsFailure: the process died or went silent.
        """
        buf = self._buf
        buf[:] = self.process.recv()  # one reply_size copy: _obs and _raw are views of buf
        r = self.result
        r.kind, r.end, r.events, r.steps = P.REPLY_HEADER.unpack_from(buf)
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
        return self.info_and_reward()[0]

    def info_and_reward(self) -> tuple[dict[str, Any], float]:
        """:meth:`info` and :attr:`reward` of the last reply, from one conversion of the raw
        values (the env's per-step path)."""
        r = self.result
        return self._build_info(self._buf, r.events, r.end, self.collisions, r.failed, self._length,
                                self._curv_view.copy())
