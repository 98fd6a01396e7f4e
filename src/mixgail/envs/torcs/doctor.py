"""``mixgail torcs doctor``: what of TORCS is installed, what is missing, and whether it runs.

It sits above the env (its last check launches ``mixgail/Torcs-v0``), which itself uses the
lookups of :mod:`mixgail.envs.torcs.install`.
"""

from __future__ import annotations

import shutil
import time
from dataclasses import dataclass
from pathlib import Path

# The lookups are read through the module (not imported by name) so that there is one
# definition of each, the one mixgail.envs.torcs.install holds at call time.
from mixgail.envs.torcs import install
from mixgail.envs.torcs.env import TorcsEnv

__all__ = ["Check", "doctor"]


@dataclass(frozen=True)
class Check:
    """One line of ``mixgail torcs doctor``."""

    name: str
    ok: bool
    detail: str
    fix: str = ""


def doctor(launch: bool = True) -> list[Check]:
    """What is installed and what is missing, with the command that fixes each gap.

    With ``launch`` (and everything present) it also starts TORCS once and drives a few
    steps.
    """
    checks: list[Check] = []
    binary, data = install.find_system_torcs()
    checks.append(Check("torcs", binary is not None, str(binary) if binary else "torcs-bin not found",
                        "apt-get install -y torcs"))
    checks.append(Check("torcs-data", data is not None, str(data) if data else "tracks not found",
                        "apt-get install -y torcs-data"))
    cxx = shutil.which("g++") or shutil.which("c++")
    checks.append(Check("c++ compiler", cxx is not None, cxx or "g++ not found",
                        "apt-get install -y g++"))
    plib = Path("/usr/include/plib/sg.h").is_file()
    checks.append(Check("plib headers", plib, "/usr/include/plib/sg.h" if plib else "missing",
                        "apt-get install -y libplib-dev"))
    inc = (install.include_dir() / "robot.h").is_file()
    checks.append(Check("torcs headers", inc, str(install.include_dir()) if inc else "not cached",
                        install._deb_source_hint() + " && mixgail torcs install"))
    robot = install.robot_path()
    checks.append(Check("bridge robot", robot.is_file(),
                        str(robot) if robot.is_file() else "not built for this bridge.cpp",
                        "mixgail torcs install"))
    if launch and all(c.ok for c in checks):
        checks.append(_launch_check())
    return checks


def _launch_check() -> Check:
    try:
        env = TorcsEnv()
        try:
            t0 = time.perf_counter()
            env.reset(seed=0)
            t1 = time.perf_counter()
            n = 0
            while n < 2000:
                _, _, term, trunc, _ = env.step([0.0, 0.3, 0.0])
                n += 1
                if term or trunc:
                    env.reset()
            t2 = time.perf_counter()
        finally:
            env.close()
    except Exception as exc:  # the check reports any failure as a line
        return Check("launch", False, f"{type(exc).__name__}: {exc}", "mixgail torcs install --force")
    return Check("launch", True, f"first observation in {1e3 * (t1 - t0):.0f} ms, "
                                 f"{n / (t2 - t1):,.0f} steps/s")
