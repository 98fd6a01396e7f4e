"""Starting rollout workers and calling them: local processes or Ray actors.

Both pools hold one :class:`~mixgail.data.workers.RolloutWorker` per
:class:`~mixgail.data.workers.WorkerSpec` and offer the same two calls, each answered in worker
order whatever order the workers finish in:

- ``call(method, *args)``: every worker runs ``RolloutWorker.method(*args)``, all at once;
- ``call_each(method, args)``: worker w runs it with ``args[w]``.

``backend="local"`` (:class:`LocalWorkerPool`): one process per worker on this machine, worker w
pinned to the w-th CPU this process may use. The processes come from multiprocessing's fork
server, which imports this module once and forks each worker from that clean state (no torch
threads or numba state of the learner's are forked, and a worker starts in milliseconds
instead of the seconds an interpreter takes to import torch). ``backend="ray"`` (:class:`RayWorkerPool`): one Ray actor per worker (one CPU
each), spread over the cluster's nodes; the weights go into Ray's object store once per call
(``ray.put``) and every actor reads them from there. The workers of one machine are numbered
to get a CPU each.

Errors: a :class:`MixgailError` in a worker (a bad env setting, TORCS missing) is raised in the
learner as one line naming the worker; any other exception keeps the worker's traceback (a
bug). A worker that dies is a MixgailError too.

A call that does not complete (Ctrl-C while the learner waits, a worker that died) closes the
pool: the workers' state would no longer match the learner's, so no later call may use them
(the run resumes from its checkpoint instead).

Shutdown: :meth:`close` (also run when the pool is garbage-collected and at interpreter exit)
asks every worker to close its env, waits a bounded time, then terminates what is left. A
local worker also ends by itself, closing its env, when the learner disappears without closing
it (SIGTERM, SIGKILL: its end of the pipe reports EOF) and on SIGTERM; it ignores SIGINT,
which a Ctrl-C sends to the whole process group, because the learner decides what a Ctrl-C
does (it closes the pool on its way out).
"""

from __future__ import annotations

import os
import pickle
import signal
import threading
import time
import traceback
import weakref
from collections.abc import Sequence
from typing import Any, Protocol

from mixgail.data.workers import RolloutWorker, WorkerSpec
from mixgail.errors import MixgailError

BACKENDS = ("local", "ray")

CLOSE_TIMEOUT_S = 20.0
"""How long workers get to close their envs before they are terminated."""

RAY_START_TIMEOUT_S = 120.0
"""How long Ray may take to place and start every actor (a cluster with too few free CPUs
would otherwise wait forever)."""


class WorkerPool(Protocol):
    """What the learner needs from a pool of rollout workers."""

    num_workers: int
    spaces: tuple[Any, Any]
    """The workers' single observation and action spaces (worker 0's; all step the same env)."""

    def call(self, method: str, *args: Any) -> list[Any]: ...

    def call_each(self, method: str, args: Sequence[tuple[Any, ...]]) -> list[Any]: ...

    def close(self) -> None: ...


def make_worker_pool(specs: Sequence[WorkerSpec], backend: str = "local", address: str | None = None) -> WorkerPool:
    """Start one worker per spec on ``backend`` (each ``start``-ed on its CPU slot).

    Args:
        specs: one per worker, in worker order.
        backend: ``local`` (processes on this machine) or ``ray`` (actors on a Ray cluster).
        address: ray only: the cluster's ``HOST:PORT`` (default: ``RAY_ADDRESS``, else a Ray
            instance started on this machine; see :mod:`mixgail.ray_cluster`).
    """
    if backend not in BACKENDS:
        raise MixgailError(f"unknown rollout backend {backend!r}; known: {', '.join(BACKENDS)}")
    if backend == "local":
        if address:
            raise MixgailError("a Ray address applies to the ray backend only (--backend ray)")
        return LocalWorkerPool(specs)
    return RayWorkerPool(specs, address)


def _one_line(worker: int, message: str) -> str:
    return f"rollout worker {worker}: {message.splitlines()[0] if message else 'failed'}"


# ---------------------------------------------------------------------------------------- local
def _serve(spec: WorkerSpec, conn: Any) -> None:
    """A local worker's process: answer the learner's calls until it says close or goes away."""
    # SIGINT is the learner's to handle (module docstring); SIGTERM unwinds through the
    # finally below, so that the env's simulators and folders go with this process.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, lambda signum, frame: (_ for _ in ()).throw(SystemExit(143)))
    worker = RolloutWorker(spec)
    try:
        while True:
            try:
                method, args = pickle.loads(conn.recv_bytes())
            except (EOFError, OSError):  # the learner is gone: nobody will read a reply
                return
            if method == "close":
                worker.close()
                _reply(conn, ("ok", None))
                return
            try:
                reply = ("ok", getattr(worker, method)(*args))
            except MixgailError as exc:
                reply = ("user-error", str(exc))
            except Exception:  # a bug: the learner shows its traceback
                reply = ("error", traceback.format_exc())
            if not _reply(conn, reply):
                return
    finally:
        worker.close()


def _reply(conn: Any, reply: tuple[str, Any]) -> bool:
    """Send a reply; False when the learner is gone."""
    try:
        # Plain pickle, not the Connection's own: torch registers reductions there that would
        # move tensors through shared memory, which a short message does not need.
        conn.send_bytes(pickle.dumps(reply, protocol=pickle.HIGHEST_PROTOCOL))
        return True
    except (BrokenPipeError, OSError):
        return False


def _shutdown(procs: list[Any], conns: list[Any], timeout: float) -> None:
    """Ask every worker to close, wait up to ``timeout`` s, then terminate and kill what is left."""
    for conn in conns:
        try:
            conn.send_bytes(pickle.dumps(("close", ()), protocol=pickle.HIGHEST_PROTOCOL))
        except (BrokenPipeError, OSError):
            pass
    deadline = time.monotonic() + timeout
    for proc in procs:
        proc.join(max(0.0, deadline - time.monotonic()))
    for proc in procs:
        if proc.is_alive():
            proc.terminate()  # SIGTERM: the worker still closes its env
    for proc in procs:
        proc.join(5.0)
        if proc.is_alive():
            proc.kill()
            proc.join()
    for conn in conns:
        conn.close()


class LocalWorkerPool:
    """One spawned process per worker on this machine (see the module docstring)."""

    def __init__(self, specs: Sequence[WorkerSpec], close_timeout: float = CLOSE_TIMEOUT_S) -> None:
        import multiprocessing as mp

        for spec in specs:
            try:
                pickle.dumps(spec)
                importable = isinstance(spec.env, str) or getattr(spec.env, "__module__", "__main__") != "__main__"
            except Exception:
                importable = False
            if not importable:
                raise MixgailError(
                    f"local rollout workers import the env callable by name: give an env id or a function "
                    f"defined in a module (not a lambda, not __main__), got {spec.env!r}; --backend ray ships any callable"
                )
        if "forkserver" in mp.get_all_start_methods():
            ctx = mp.get_context("forkserver")
            ctx.set_forkserver_preload([__name__])
        else:
            ctx = mp.get_context("spawn")
        self.num_workers = len(specs)
        self._procs: list[Any] = []
        self._conns: list[Any] = []
        # Closed however the pool ends: close(), garbage collection or interpreter exit.
        self._finalizer = weakref.finalize(self, _shutdown, self._procs, self._conns, close_timeout)
        on_main = threading.current_thread() is threading.main_thread()
        for spec in specs:
            ours, theirs = ctx.Pipe(duplex=True)
            # A daemon: if the learner's interpreter exits without closing the pool,
            # multiprocessing terminates it (SIGTERM: it still closes its env).
            proc = ctx.Process(target=_serve, args=(spec, theirs), daemon=True,
                               name=f"mixgail-rollout-{spec.index}")
            # Started with SIGINT ignored, so that a Ctrl-C while its interpreter starts cannot
            # kill it half-way (the child keeps an inherited SIG_IGN).
            previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if on_main else None
            try:
                proc.start()
            finally:
                if previous is not None:
                    signal.signal(signal.SIGINT, previous)
            theirs.close()  # only the child holds its end: the learner's exit is its EOF
            self._procs.append(proc)
            self._conns.append(ours)
        try:
            self.spaces = self.call_each("start", [(w,) for w in range(self.num_workers)])[0]
        except BaseException:
            self.close()
            raise

    def call(self, method: str, *args: Any) -> list[Any]:
        return self.call_each(method, [args] * self.num_workers)

    def call_each(self, method: str, args: Sequence[tuple[Any, ...]]) -> list[Any]:
        if not self._finalizer.alive:
            raise MixgailError("the rollout workers have been closed")
        try:
            for conn, a in zip(self._conns, args):
                try:
                    conn.send_bytes(pickle.dumps((method, tuple(a)), protocol=pickle.HIGHEST_PROTOCOL))
                except (BrokenPipeError, OSError):
                    pass  # reported below, with its exit code
            # Every reply is read before anything is raised: the pipes stay in step.
            replies = [self._receive(w) for w in range(self.num_workers)]
        except BaseException:  # interrupted half-way: the pipes are out of step
            self.close()
            raise
        if any(status == "died" for status, _ in replies):
            self.close()
        for w, (status, value) in enumerate(replies):
            if status == "user-error":
                raise MixgailError(_one_line(w, value))
            if status == "died":
                raise MixgailError(_one_line(w, value))
            if status == "error":
                raise RuntimeError(f"rollout worker {w} failed:\n{value}")
        return [value for _, value in replies]

    def _receive(self, w: int) -> tuple[str, Any]:
        try:
            return pickle.loads(self._conns[w].recv_bytes())
        except (EOFError, OSError):
            proc = self._procs[w]
            proc.join(5.0)
            return "died", f"the worker process stopped (exit code {proc.exitcode})"

    def close(self) -> None:
        """Close every worker's env and end the processes (idempotent)."""
        self._finalizer()


# ------------------------------------------------------------------------------------------ ray
def _ray_shutdown(ray: Any, actors: list[Any], started_here: bool, timeout: float) -> None:
    try:
        if actors:
            try:
                ray.get([a.close.remote() for a in actors], timeout=timeout)
            except Exception:
                pass  # a dead or stuck actor: killed below
            for actor in actors:
                try:
                    ray.kill(actor)
                except Exception:
                    pass
    finally:
        if started_here and ray.is_initialized():
            ray.shutdown()


class RayWorkerPool:
    """One Ray actor per worker (see the module docstring)."""

    def __init__(self, specs: Sequence[WorkerSpec], address: str | None = None,
                 start_timeout: float = RAY_START_TIMEOUT_S, close_timeout: float = CLOSE_TIMEOUT_S) -> None:
        from mixgail.ray_cluster import connect, import_ray

        ray = import_ray()
        self._ray = ray
        self.num_workers = len(specs)
        self._actors: list[Any] = []
        started_here = connect(address, num_cpus=max(os.cpu_count() or 1, len(specs)))
        self._finalizer = weakref.finalize(self, _ray_shutdown, ray, self._actors, started_here, close_timeout)
        try:
            self._start(specs, start_timeout)
        except BaseException:
            self.close()
            raise

    def _start(self, specs: Sequence[WorkerSpec], timeout: float) -> None:
        ray = self._ray
        free = ray.cluster_resources().get("CPU", 0)
        if free < len(specs):
            raise MixgailError(
                f"--rollout-workers {len(specs)} needs {len(specs)} CPUs of the Ray cluster (one per worker); "
                f"it has {free:g}: add nodes or use fewer workers"
            )
        remote = ray.remote(num_cpus=1, max_restarts=0)(RolloutWorker)
        # SPREAD: one worker per node first, so that a cluster's machines share the work.
        self._actors.extend(remote.options(scheduling_strategy="SPREAD").remote(spec) for spec in specs)
        try:
            places = ray.get([a.where.remote() for a in self._actors], timeout=timeout)
        except ray.exceptions.GetTimeoutError:
            raise MixgailError(
                f"the Ray cluster did not start {len(specs)} rollout workers within {timeout:g} s "
                "(not enough free CPUs?)"
            ) from None
        # Number the workers of each machine: that number is the CPU each pins to there.
        slots, seen = [], {}
        for host, _ in places:
            slots.append(seen.get(host, 0))
            seen[host] = slots[-1] + 1
        self.spaces = self.call_each("start", [(slot,) for slot in slots])[0]

    def call(self, method: str, *args: Any) -> list[Any]:
        if not self._finalizer.alive:
            raise MixgailError("the rollout workers have been closed")
        # Put each argument into the object store once; every actor reads the same copy.
        refs = tuple(self._ray.put(a) for a in args)
        return self._get([getattr(actor, method).remote(*refs) for actor in self._actors])

    def call_each(self, method: str, args: Sequence[tuple[Any, ...]]) -> list[Any]:
        if not self._finalizer.alive:
            raise MixgailError("the rollout workers have been closed")
        return self._get([getattr(actor, method).remote(*a) for actor, a in zip(self._actors, args)])

    def _get(self, refs: list[Any]) -> list[Any]:
        ray = self._ray
        out = []
        try:
            for ref in refs:
                out.append(ray.get(ref))
        except ray.exceptions.RayTaskError as exc:
            w = len(out)
            ray.wait(refs, num_returns=len(refs), timeout=CLOSE_TIMEOUT_S)  # let the others finish
            cause = getattr(exc, "cause", None)
            if isinstance(cause, MixgailError):
                raise MixgailError(_one_line(w, str(cause))) from None
            raise RuntimeError(f"rollout worker {w} failed:\n{exc}") from None
        except ray.exceptions.RayActorError as exc:
            self.close()
            raise MixgailError(_one_line(len(out), f"the Ray actor died ({str(exc).splitlines()[0]})")) from None
        except BaseException:  # interrupted: the actors went on without the learner
            self.close()
            raise
        return out

    def close(self) -> None:
        """Close every worker's env, end the actors and, if this pool connected to Ray, disconnect."""
        self._finalizer()
