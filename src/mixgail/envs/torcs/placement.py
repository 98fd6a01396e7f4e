"""Where TORCS and its Python controller run (docs/torcs.md, "Placement").

On this kind of KVM guest a cross-CPU wake-up costs more than a simulation step, so a
lockstep TORCS whose simulator and controller sit on different CPUs runs several times
slower than one where they share a CPU (bench/torcs_speed.py measures both through plain
``gymnasium.make``; the figures are in bench/results/torcs_speed.json). The defaults therefore place them:

- the single env (``mixgail/Torcs-v0``): torcs-bin and the controlling thread on one CPU
  (the one the controller is running on), unless the user already restricted this
  process's affinity (then nothing is changed); the controller's previous affinity comes
  back when the env closes;
- the vector env: simulator i on CPU ``cpus[i % len(cpus)]`` (round-robin), the controller
  left where the OS puts it.

``placement=False`` (single env) / ``pin=False`` (vector env) turns placement off: children
then inherit the controller's affinity.
"""

from __future__ import annotations

import os
from collections.abc import Sequence

from mixgail.errors import MixgailError


def allowed_cpus() -> list[int]:
    """The CPUs this process may run on."""
    return sorted(os.sched_getaffinity(0))


def check_cpus(cpus: Sequence[int], option: str = "cpus") -> list[int]:
    """``cpus`` as a list, or a one-line MixgailError naming the CPUs this process may not use."""
    allowed = set(allowed_cpus())
    chosen = [int(c) for c in cpus]
    if not chosen:
        raise MixgailError(f"{option} is empty")
    bad = sorted(set(chosen) - allowed)
    if bad:
        raise MixgailError(
            f"{option} names CPU(s) {', '.join(map(str, bad))} that this process may not use "
            f"(allowed: {', '.join(map(str, sorted(allowed)))})"
        )
    return chosen


def user_set_affinity() -> bool:
    """Whether this process runs on fewer CPUs than the machine has online (taskset, cgroups)."""
    return len(os.sched_getaffinity(0)) < (os.cpu_count() or 1)


def current_cpu() -> int:
    """The CPU the calling thread runs on now (the lowest allowed one if that is unknown)."""
    try:
        cpu = os.sched_getcpu() if hasattr(os, "sched_getcpu") else _libc_getcpu()
    except OSError:
        cpu = -1
    allowed = allowed_cpus()
    return cpu if cpu in allowed else allowed[0]


def _libc_getcpu() -> int:
    import ctypes

    return int(ctypes.CDLL(None, use_errno=True).sched_getcpu())


class ControllerPin:
    """Pins the calling thread to one CPU until :meth:`release` restores its affinity."""

    def __init__(self, cpu: int) -> None:
        self.cpu = int(cpu)
        self._previous = os.sched_getaffinity(0)
        os.sched_setaffinity(0, {self.cpu})

    def release(self) -> None:
        if self._previous is not None:
            try:
                os.sched_setaffinity(0, self._previous)
            except OSError:
                pass  # the CPUs went away (cgroup change): keep what we have
            self._previous = None


def place_single_env(cpu: int | None, placement: bool) -> tuple[int | None, ControllerPin | None]:
    """The CPU for torcs-bin and, when the controller is pinned with it, its pin.

    ``cpu`` is the user's choice (validated); None lets placement choose the controller's
    current CPU. With ``placement=False`` only an explicit ``cpu`` pins torcs-bin.
    """
    if cpu is not None:
        cpu = check_cpus([cpu], "cpu")[0]
    if not placement:
        return cpu, None
    if user_set_affinity():  # the user placed this process: respect it
        return cpu, None
    chosen = current_cpu() if cpu is None else cpu
    return chosen, ControllerPin(chosen)
