"""Running many training runs: a local process pool (default) or a Ray cluster.

Each run is a :class:`RunSpec` (a run directory and a resolved config, plain JSON values), so
both backends ship the same thing and write the same directory layout. A run directory is
finished when it holds ``done.json``; a sweep run again skips finished runs and resumes
unfinished ones from their last checkpoint. A run that raises is retried once (resuming
from its checkpoint) and reported if it fails again. Ctrl-C stops the sweep; every run keeps
its last checkpoint, so the same command continues it.
"""

from __future__ import annotations

import csv
import json
import os
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mixgail.checkpoint import atomic_write_text
from mixgail.errors import MixgailError

BACKENDS = ("local", "ray")
DONE_FILE = "done.json"


@dataclass(frozen=True)
class RunSpec:
    """One training run: where it writes and what it runs (``config`` as AdversarialConfig fields)."""

    run_dir: str
    config: dict[str, Any]

    @property
    def budget(self) -> int:
        return int(self.config["steps"])


@dataclass
class RunResult:
    run_dir: str
    status: str
    """"done", "skipped" (already finished) or "failed"."""
    message: str = ""
    attempts: int = 1
    final: dict[str, float] = field(default_factory=dict)


def is_done(run_dir: str | os.PathLike) -> bool:
    return (Path(run_dir) / DONE_FILE).exists()


def run_one(spec: RunSpec) -> RunResult:
    """Run (or resume, or skip) one spec in this process; never raises for a failed run."""
    import torch

    from mixgail.trainers.adversarial import CHECKPOINT_FILE, train_adversarial
    from mixgail.trainers.config import AdversarialConfig

    run_dir = Path(spec.run_dir)
    if is_done(run_dir):
        return RunResult(spec.run_dir, "skipped")
    try:
        config = AdversarialConfig.from_dict(dict(spec.config))
        torch.set_num_threads(config.torch_threads)
        resume = (run_dir / CHECKPOINT_FILE).exists()
        final = train_adversarial(config, run_dir, resume=resume)
        atomic_write_text(run_dir / DONE_FILE, json.dumps({"final": final}, indent=2) + "\n")
        return RunResult(spec.run_dir, "done", final={k: float(v) for k, v in final.items()})
    except KeyboardInterrupt:
        raise
    except Exception as exc:  # reported to the sweep, which retries once
        tail = traceback.format_exc().strip().splitlines()[-1]
        return RunResult(spec.run_dir, "failed", message=f"{type(exc).__name__}: {exc}".splitlines()[0] or tail)


def _worker_init() -> None:
    # One thread per worker: the pool already uses every core.
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import torch

    torch.set_num_threads(1)


def _steps_done(run_dir: Path) -> int:
    """Env steps of the last row of a run's progress.csv (0 if none yet)."""
    path = run_dir / "progress.csv"
    try:
        with path.open(newline="") as f:
            last = None
            for last in csv.DictReader(f):
                pass
        return int(float(last["env_steps"])) if last else 0
    except (OSError, KeyError, ValueError, TypeError, csv.Error):
        return 0


class _Progress:
    """A live display of the sweep: runs done and env steps done over the whole sweep, with
    the time left estimated from the env-step rate so far."""

    def __init__(self, specs: Sequence[RunSpec], show: bool) -> None:
        self.specs = list(specs)
        self.total = sum(s.budget for s in specs)
        self.runs_done = 0
        self.show = show
        self._progress = None
        if show:
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

            self._progress = Progress(
                TextColumn("[bold]{task.description}"), BarColumn(), TextColumn("{task.percentage:>5.1f}%"),
                MofNCompleteColumn(), TimeRemainingColumn(), transient=False,
            )
            self._steps = self._progress.add_task("env steps", total=self.total)
            self._runs = self._progress.add_task("runs done", total=len(self.specs))
            self._progress.start()

    def update(self) -> None:
        if self._progress is None:
            return
        done = sum(min(s.budget, s.budget if is_done(s.run_dir) else _steps_done(Path(s.run_dir))) for s in self.specs)
        self._progress.update(self._steps, completed=done)
        self._progress.update(self._runs, completed=self.runs_done)

    def close(self) -> None:
        if self._progress is not None:
            self.update()
            self._progress.stop()


def run_sweep(
    specs: Sequence[RunSpec],
    backend: str = "local",
    workers: int | None = None,
    address: str | None = None,
    show_progress: bool = True,
    log: Callable[[str], None] = print,
) -> list[RunResult]:
    """Run every spec (skipping finished ones); returns one result per spec, in order.

    Args:
        specs: the runs.
        backend: "local" (a process pool, one worker per core, one torch thread each) or "ray".
        workers: pool size (local; default ``os.cpu_count()``).
        address: Ray cluster address (default: start a local Ray instance).
        show_progress: live display of runs done and time left.
        log: where one-line status messages go.
    """
    if backend not in BACKENDS:
        raise MixgailError(f"unknown backend {backend!r}; known: {', '.join(BACKENDS)}")
    results: dict[str, RunResult] = {}
    pending = []
    for spec in specs:
        if is_done(spec.run_dir):
            results[spec.run_dir] = RunResult(spec.run_dir, "skipped")
        else:
            pending.append(spec)
    if results:
        log(f"skipping {len(results)} finished run(s)")
    progress = _Progress(specs, show_progress and bool(pending))
    progress.runs_done = len(results)
    try:
        if pending:
            runner = _run_local if backend == "local" else _run_ray
            for result in runner(pending, workers, address, progress):
                results[result.run_dir] = result
                progress.runs_done += 1
                if result.status == "failed":
                    log(f"run failed twice: {result.run_dir}: {result.message}")
    except KeyboardInterrupt:
        progress.close()
        log("interrupted: finished runs are kept and unfinished ones keep their last checkpoint; "
            "run the same command again to continue")
        raise
    progress.close()
    return [results[s.run_dir] for s in specs]


def _run_local(specs: Sequence[RunSpec], workers: int | None, address: str | None, progress: _Progress):
    """A spawn-context process pool. A worker process that dies (killed, out of memory)
    breaks the pool: its runs count as failed attempts and a fresh pool takes over. Scripts
    that call this need the usual ``if __name__ == "__main__":`` guard (spawn re-imports)."""
    import concurrent.futures as cf
    import multiprocessing as mp

    workers = max(1, min(workers or os.cpu_count() or 1, len(specs)))
    ctx = mp.get_context("spawn")  # a clean interpreter per worker (no forked torch state)
    attempts = {s.run_dir: 0 for s in specs}
    by_dir = {s.run_dir: s for s in specs}
    queue = [s.run_dir for s in specs]
    while queue:
        pool = cf.ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_worker_init)
        futures: dict[cf.Future, str] = {}

        def submit(run_dir: str) -> None:
            attempts[run_dir] += 1
            futures[pool.submit(run_one, by_dir[run_dir])] = run_dir

        try:
            for run_dir in queue:
                submit(run_dir)
            queue = []
            while futures and not _broken(pool):
                done, _ = cf.wait(list(futures), timeout=1.0, return_when=cf.FIRST_COMPLETED)
                progress.update()
                retry = []
                for fut in done:
                    run_dir = futures.pop(fut)
                    try:
                        result = fut.result()
                    except Exception as exc:  # the worker process died, which breaks the pool
                        result = RunResult(run_dir, "failed", message=f"worker died: {exc}".splitlines()[0])
                    if result.status == "failed" and attempts[run_dir] < 2:
                        retry.append(run_dir)
                        continue
                    result.attempts = attempts[run_dir]
                    yield result
                if _broken(pool):
                    queue = retry
                else:
                    for run_dir in retry:
                        submit(run_dir)
            # A broken pool: what is still in it starts again in a fresh one.
            queue += list(futures.values())
        except KeyboardInterrupt:
            for fut in futures:
                fut.cancel()
            pool.shutdown(wait=False, cancel_futures=True)
            raise
        pool.shutdown(wait=True, cancel_futures=True)


def _broken(pool) -> bool:
    return bool(getattr(pool, "_broken", False))


def _run_ray(specs: Sequence[RunSpec], workers: int | None, address: str | None, progress: _Progress):
    try:
        import ray
    except ImportError:
        raise MixgailError("the ray backend needs Ray: python3 -m pip install -c constraints.txt 'ray[default]'") from None
    started_here = not ray.is_initialized()
    if started_here:
        kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False, "ignore_reinit_error": True}
        if address:
            kwargs["address"] = address
        elif workers:
            kwargs["num_cpus"] = workers
        ray.init(**kwargs)
    remote = ray.remote(num_cpus=1)(_ray_entry)
    attempts = {s.run_dir: 1 for s in specs}
    by_dir = {s.run_dir: s for s in specs}
    refs = {remote.remote(s): s.run_dir for s in specs}
    try:
        while refs:
            ready, _ = ray.wait(list(refs), num_returns=1, timeout=1.0)
            progress.update()
            for ref in ready:
                run_dir = refs.pop(ref)
                try:
                    result = ray.get(ref)
                except Exception as exc:  # the task's worker died
                    result = RunResult(run_dir, "failed", message=f"ray task died: {exc}".splitlines()[0])
                if result.status == "failed" and attempts[run_dir] < 2:
                    attempts[run_dir] += 1
                    refs[remote.remote(by_dir[run_dir])] = run_dir
                    continue
                result.attempts = attempts[run_dir]
                yield result
    except KeyboardInterrupt:
        for ref in refs:
            ray.cancel(ref, force=True)
        raise
    finally:
        if started_here:
            ray.shutdown()


def _ray_entry(spec: RunSpec) -> RunResult:
    _worker_init()
    return run_one(spec)

