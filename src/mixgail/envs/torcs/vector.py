"""Native vector ``mixgail/Torcs-v0``: one TORCS process per worker, stepped in lockstep.

``gymnasium.make_vec("mixgail/Torcs-v0", num_envs=B, vectorization_mode="vector_entry_point")``
returns :class:`TorcsVectorEnv`. The policy runs batched in the caller's rollout; each step
sends the B actions to the B TORCS processes first and only then waits for the B replies, so
the simulators run in parallel, one per core (each pinned to its own CPU by default: unpinned,
two instances ran slower than one; bench/torcs_speed.py).

Conventions (docs/DESIGN.md), as in Racing-v0's batched env:

* ``reset(seed=s)`` seeds sub-env i with ``s + i``; sub-env i draws its start poses from its
  own Generator in the same order as the single env.
* Same-step autoreset: when sub-env i ends, ``obs[i]`` is already the first observation of
  its next episode; ``info["final_obs"]`` (B, 29) holds the observation each env reached in
  this step before any reset, mask ``info["_final_obs"]``; ``info["final_info"]`` holds that
  step's info arrays, mask ``info["_final_info"]``.
* The time limit (``max_episode_steps``, passed by ``make_vec`` from the registration) is
  enforced here: truncated when an episode reaches it without terminating.
* A TORCS process that dies mid-episode truncates that sub-env's episode
  (``info["torcs_failure"]``); the worker is relaunched within the same step and its next
  episode starts, so training goes on.
"""

from __future__ import annotations

import os
from typing import Any, Sequence

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from mixgail.envs.racing import action_space, observation_space
from mixgail.envs.torcs import protocol as P
from mixgail.envs.torcs.env import TERMINAL_ENDS, TRUNCATING_ENDS, make_config
from mixgail.envs.torcs.install import find_torcs
from mixgail.envs.torcs.launch import TorcsFailure
from mixgail.envs.torcs.worker import CURVATURE_KEY, INFO_RAW, TorcsWorker
from mixgail.errors import MixgailError
from mixgail.envs.torcs.placement import check_cpus
from mixgail.envs.vector_state import sub_env_generators

__all__ = ["TorcsVectorEnv", "default_cpus"]

def _load_sched_getcpu():
    """libc's sched_getcpu() (the CPU the calling thread runs on), or None."""
    try:
        import ctypes

        fn = ctypes.CDLL(None, use_errno=True).sched_getcpu
        fn.restype = ctypes.c_int
        fn.argtypes = []
        return fn if fn() >= 0 else None
    except (OSError, AttributeError):
        return None


_sched_getcpu = _load_sched_getcpu()

_TERMINAL = np.zeros(16, dtype=bool)
_TERMINAL[list(TERMINAL_ENDS)] = True
_TRUNCATING = np.zeros(16, dtype=bool)
_TRUNCATING[list(TRUNCATING_ENDS)] = True


def default_cpus() -> list[int]:
    """The CPUs this process may run on (one TORCS worker per CPU by default)."""
    return sorted(os.sched_getaffinity(0))


class TorcsVectorEnv(VectorEnv):
    """B TORCS processes stepped together (see the module docstring).

    Args:
        num_envs: B (None: one per CPU this process may use).
        max_episode_steps: time limit per episode (None: none).
        pin: pin worker i to CPU ``cpus[i % len(cpus)]``.
        cpus: the CPUs to pin to (default: :func:`default_cpus`).
        render_mode: must be None (TORCS runs without graphics).
        launch_timeout, step_timeout, controller_timeout: see
            :class:`~mixgail.envs.torcs.launch.TorcsProcess`.
        spin_us: how long each robot polls for its next command before it blocks (see
            :class:`~mixgail.envs.torcs.launch.TorcsProcess`). The default, 100 us, covers
            the controller's work between steps at small B: the robots on other CPUs than
            the controller then need no cross-CPU wake-up (bench/torcs_speed.py compares it
            with blocking at once).
        **config: the fields of :class:`~mixgail.envs.torcs.config.TorcsConfig`.
    """

    metadata = {"render_modes": [], "render_fps": 50, "autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, num_envs: int | None = None, max_episode_steps: int | None = None,
                 pin: bool = True, cpus: Sequence[int] | None = None,
                 render_mode: str | None = None, launch_timeout: float = 10.0,
                 step_timeout: float = 30.0, controller_timeout: float = 3600.0,
                 spin_us: float = 100.0, **config: Any):
        if render_mode is not None:
            raise MixgailError("Torcs-v0 runs TORCS without graphics: render_mode must be None")
        cpus = check_cpus(cpus, "cpus") if cpus is not None else default_cpus()
        num_envs = len(cpus) if num_envs is None else num_envs
        if not isinstance(num_envs, int) or num_envs < 1:
            raise MixgailError(f"num_envs must be an int >= 1, got {num_envs!r}")
        if max_episode_steps is not None and (not isinstance(max_episode_steps, int)
                                              or max_episode_steps < 1):
            raise MixgailError(f"max_episode_steps must be an int >= 1 or None, got "
                               f"{max_episode_steps!r}")
        self.config, category = make_config(config, type(self))
        paths = find_torcs()
        self.num_envs = num_envs
        self.max_episode_steps = max_episode_steps
        self.render_mode = None
        self.single_observation_space = observation_space()
        self.single_action_space = action_space()
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.workers = [
            TorcsWorker(paths, self.config, category,
                        cpu=(cpus[i % len(cpus)] if pin and cpus else None),
                        launch_timeout=launch_timeout, step_timeout=step_timeout,
                        controller_timeout=controller_timeout, spin_us=spin_us)
            for i in range(num_envs)
        ]
        self._rngs: list[np.random.Generator] | None = None
        self._all = list(range(num_envs))
        self._cpu_of = [w.process.cpu for w in self.workers]
        self._pinned = pin and bool(cpus)
        self._by_cpu: dict[int, list[int]] = {}
        for i, c in enumerate(self._cpu_of):
            if c is not None:
                self._by_cpu.setdefault(c, []).append(i)
        self._failed = np.zeros(num_envs, dtype=bool)
        self._collisions = np.zeros(num_envs, dtype=np.int64)
        self._steps = np.zeros(num_envs, dtype=np.int64)
        self._ones = np.ones(num_envs, dtype=bool)
        self._ones.flags.writeable = False
        self._launch_all()

    # ------------------------------------------------------------------ workers
    def _launch_all(self) -> None:
        """Start every TORCS process at once, then wait for them (they load in parallel)."""
        for w in self.workers:
            w.spawn()
        for w in self.workers:
            w.wait_ready()
        hello = self.workers[0].hello
        names = hello.raw_names
        # One reply per row of one byte buffer: each worker's reply is received straight
        # into its row, and the batch is parsed with one structured view (no per-worker
        # numpy work in the hot path).
        self._size = hello.reply_size
        self._batch = bytearray(self.num_envs * self._size)
        mv = memoryview(self._batch)
        self._rows = [mv[i * self._size:(i + 1) * self._size] for i in range(self.num_envs)]
        self._recs = np.frombuffer(self._batch, dtype=P.reply_dtype(len(names)))
        idx = {n: i for i, n in enumerate(names)}
        self._info_idx = [(n, idx[n]) for n in INFO_RAW]
        curv = [i for n, i in idx.items() if n.startswith("curv_")]
        self._curv = slice(min(curv), max(curv) + 1)
        self._i_reward = idx["reward"]
        self._i_dist = idx["distance_raced"]
        self._i_speed = idx["speed_x"]
        self._length = hello.length
        self._mask_keys: list[str] | None = None  # "_" + every info key, from the first info

    @property
    def _raw(self) -> np.ndarray:
        """(B, R) raw values of the last replies (a view; the scripted driver reads it)."""
        return self._recs["raw"]

    def _fail(self, i: int) -> None:
        """Worker i is lost: its row keeps the last reply, marked as a failure."""
        self.workers[i].fail()
        self._failed[i] = True
        self._recs["end"][i] = P.END_FAILURE
        self._recs["events"][i] = 0
        self._recs["raw"][i, self._i_reward] = 0.0

    def _relaunch_reset(self, i: int) -> None:
        """Relaunch worker i if needed and start its episode (slow path, after a failure)."""
        w = self.workers[i]
        w.reset(self._rngs[i])
        self._rows[i][:] = w.process.last_reply()

    def _reset_envs(self, envs: Sequence[int]) -> None:
        """Start new episodes in ``envs`` (relaunching dead workers): all RESETs go out
        before any reply is awaited."""
        pending = []
        for i in envs:
            w = self.workers[i]
            if w.needs_launch:
                self._relaunch_reset(i)
                continue
            try:
                w.send_reset(self._rngs[i])
                pending.append(i)
            except TorcsFailure:
                w.fail()
                self._relaunch_reset(i)
        for i in pending:
            w = self.workers[i]
            try:
                w.process.recv_into(self._rows[i])
                while self._recs["kind"][i] != P.KIND_FIRST:  # a late TORCS end report
                    w.process.send(P.pack_reset(float("nan"), 0.0, 0.0))
                    w.process.recv_into(self._rows[i])
            except TorcsFailure:
                w.fail()
                self._relaunch_reset(i)
        envs = list(envs)
        self._steps[envs] = 0
        self._collisions[envs] = 0
        self._failed[envs] = False

    # ------------------------------------------------------------------ seeding
    def _seed(self, seed: int | Sequence[int | None] | None) -> None:
        self._rngs = sub_env_generators(self.num_envs, seed, self._rngs)

    def _info(self) -> dict[str, Any]:
        recs = self._recs
        # One transposed copy: each raw value's (B,) column is then a contiguous row view.
        raw_t = recs["raw"].T.copy()
        end, events = recs["end"].copy(), recs["events"]
        info: dict[str, Any] = {name: raw_t[j] for name, j in self._info_idx}
        dist = info["distance_raced"]
        info["progress"] = dist / self._length
        info["lap"] = (np.maximum(dist, 0.0) // self._length).astype(np.int64)
        info["speed_kmh"] = raw_t[self._i_speed] * 3.6
        info["gear"] = info["gear"].astype(np.int64)
        info["seg_id"] = info["seg_id"].astype(np.int64)
        info["wall_contact"] = (events & P.EV_WALL) != 0
        info["car_contact"] = (events & P.EV_CAR) != 0
        info["offtrack"] = (events & P.EV_OFFTRACK) != 0
        info["collision"] = (end == P.END_WALL) | (end == P.END_OFFTRACK)
        info["collisions"] = self._collisions.copy()
        info["end"] = end
        info["torcs_failure"] = self._failed.copy()
        info[CURVATURE_KEY] = raw_t[self._curv].T
        # Every sub-env has every key: one shared, read-only mask per key.
        if self._mask_keys is None:
            self._mask_keys = [f"_{k}" for k in info]
        info.update(dict.fromkeys(self._mask_keys, self._ones))
        return info

    def reset(self, *, seed: int | Sequence[int | None] | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every sub-env (``options`` is accepted and ignored)."""
        self._seed(seed)
        self._reset_envs(range(self.num_envs))
        return self._recs["obs"].copy(), self._info()

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                  np.ndarray, dict[str, Any]]:
        if self._rngs is None:
            raise RuntimeError("TorcsVectorEnv: call reset() before step()")
        a = _check_actions(actions, self.num_envs)
        self._failed[:] = False
        # Send to every worker first: the simulators then run in parallel. The worker pinned
        # to the controller's own CPU goes last: once woken it preempts the controller, and
        # the sends after it would wait for its whole step.
        sent = [True] * self.num_envs
        for i in self._send_order():
            try:
                self.workers[i].send_step(*a[i])
            except TorcsFailure:
                sent[i] = False
                self._fail(i)
        for i, w in enumerate(self.workers):
            if sent[i]:
                try:
                    w.process.recv_into(self._rows[i])
                except TorcsFailure:
                    self._fail(i)
        self._collisions += (self._recs["events"] & P.EV_WALL) != 0
        self._steps += 1
        rewards = self._recs["raw"][:, self._i_reward].copy()
        end = self._recs["end"]
        terminated = _TERMINAL[end]
        truncated = _TRUNCATING[end]
        if self.max_episode_steps is not None:
            truncated |= (~terminated) & (self._steps >= self.max_episode_steps)
        ended = terminated | truncated
        obs = self._recs["obs"].copy()
        info = self._info()
        if ended.any():
            info["final_obs"] = obs.copy()
            info["final_info"] = {k: v for k, v in info.items()}
            self._reset_envs(np.flatnonzero(ended).tolist())
            obs = self._recs["obs"].copy()
            fresh = self._info()
            fresh["final_obs"] = info["final_obs"]
            fresh["final_info"] = info["final_info"]
            info = fresh
        else:
            info["final_obs"] = obs.copy()
            info["final_info"] = {}
        info["_final_obs"] = ended
        info["_final_info"] = ended.copy()
        return obs, rewards, terminated, truncated, info

    def _send_order(self) -> list[int]:
        """Worker indices with those pinned to the CPU this thread runs on last."""
        if _sched_getcpu is None or not self._pinned:
            return self._all
        cpu = _sched_getcpu()
        mine = self._by_cpu.get(cpu)
        if not mine:
            return self._all
        return [i for i in self._all if self._cpu_of[i] != cpu] + mine

    def close_extras(self, **kwargs: Any) -> None:
        for w in self.workers:
            w.close()

    @property
    def failures(self) -> int:
        """TORCS processes lost mid-episode so far (each was relaunched)."""
        return sum(w.failures for w in self.workers)


def _check_actions(actions: Any, num_envs: int) -> list[list[float]]:
    """The (B, 3) actions as nested lists of floats (cheap to index per worker)."""
    try:
        a = np.asarray(actions, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"Torcs-v0: actions must be numeric with shape ({num_envs}, 3), "
                         f"got {actions!r}") from None
    if a.shape != (num_envs, 3):
        raise ValueError(f"Torcs-v0: actions must have shape ({num_envs}, 3), got {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError("Torcs-v0: actions contain NaN or inf")
    return a.tolist()
