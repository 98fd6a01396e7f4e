"""One TORCS process per worker: folders, launch, lockstep messages, relaunch, clean exit.

A :class:`TorcsProcess` owns

* a private worker folder (in ``/dev/shm`` when there is one: TORCS writes a small results
  file after every race) with a ``-L`` library folder (``modules`` -> the package's modules,
  ``drivers/mixgail/mixgail.so`` -> the built robot), a ``-l`` local folder
  (``config/raceengine.xml`` and the driver file) and the race config;
* one ``torcs-bin`` child, started with its working directory in the torcs-data folder,
  ``LD_LIBRARY_PATH`` set to the package's ``lib`` folder, stdout and stderr to a log file in
  the worker folder (never a pipe that nobody reads), optionally pinned to one CPU;
* one end of a ``socketpair(AF_UNIX, SOCK_SEQPACKET)``; the child inherits the other end
  (``MIXGAIL_FD``). No port, no socket file: nothing can leak or be taken over.

torcs-bin exits with status 0 on most configuration errors, so a launch is only good once
the robot's hello arrives: :meth:`start` polls both the socket and the child until a launch
timeout, and reports the log's last lines otherwise. The robot dies with this process
(``PR_SET_PDEATHSIG``) and on EOF of its socket; :meth:`close` asks it to quit, then kills and
reaps it, so no zombie or orphan is left behind.
"""

from __future__ import annotations

import math
import os
import select
import shutil
import signal
import socket
import subprocess
import tempfile
import time
import weakref
from pathlib import Path

from mixgail.envs.torcs import protocol as P
from mixgail.envs.torcs.config import TorcsConfig
from mixgail.envs.torcs.install import TorcsPaths

__all__ = ["TorcsProcess", "TorcsFailure", "TorcsLaunchError"]


class TorcsFailure(RuntimeError):
    """The TORCS process died or stopped answering."""


class TorcsLaunchError(TorcsFailure):
    """TORCS did not come up (bad configuration, missing files, timeout)."""


def _work_root() -> str | None:
    shm = "/dev/shm"
    return shm if os.path.isdir(shm) and os.access(shm, os.W_OK) else None


_PREFIX = "mixgail-torcs-"


def _sweep_stale(root: str | None) -> None:
    """Remove worker folders left by controllers that died without cleaning up (kill -9):
    the owner's pid is part of the folder name."""
    root = root or tempfile.gettempdir()
    try:
        names = os.listdir(root)
    except OSError:
        return
    for name in names:
        if not name.startswith(_PREFIX):
            continue
        pid = name[len(_PREFIX):].split("-", 1)[0]
        if not pid.isdigit() or int(pid) == os.getpid():
            continue
        try:
            os.kill(int(pid), 0)
        except ProcessLookupError:
            shutil.rmtree(os.path.join(root, name), ignore_errors=True)
        except OSError:
            pass  # alive (another user's): leave it


def _reap(proc: subprocess.Popen, sock: socket.socket | None, folder: str | None) -> None:
    """Finalizer: kill and reap the child, close the socket, remove the folder."""
    if proc is not None and proc.poll() is None:
        try:
            proc.kill()
        except OSError:
            pass
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            pass
    if sock is not None:
        sock.close()
    if folder:
        shutil.rmtree(folder, ignore_errors=True)


class TorcsProcess:
    """A TORCS process driven in lockstep (see the module docstring).

    Args:
        paths: the installed TORCS and the built robot.
        config: the env parameters (track, car, rules, ...).
        category: the track's category folder (``road``, ``oval``, ``dirt``).
        cpu: pin the process to this CPU (None: no pinning).
        launch_timeout: seconds to wait for the robot's hello.
        step_timeout: seconds to wait for one reply before declaring the process dead.
        controller_timeout: the robot exits after this many seconds without a command
            (0: never; it still exits at once when this process dies or closes the socket).
        track_dump: ask the robot to write the track's segment table to this file.
        spin_us: after each reply the robot polls for the next command for this many
            microseconds (yielding its CPU between polls) before it blocks. Worth it when the
            controller runs on another CPU: a blocked robot is woken by an inter-processor
            interrupt, which under a hypervisor costs more than a simulation step. 0 (the
            default): block at once, best when robot and controller share a CPU.
    """

    def __init__(self, paths: TorcsPaths, config: TorcsConfig, category: str,
                 cpu: int | None = None, launch_timeout: float = 10.0,
                 step_timeout: float = 30.0, controller_timeout: float = 3600.0,
                 track_dump: str | None = None, spin_us: float = 0.0):
        self.paths = paths
        self.config = config
        self.category = category
        self.cpu = cpu
        self.launch_timeout = float(launch_timeout)
        self.step_timeout = float(step_timeout)
        self.controller_timeout = float(controller_timeout)
        self.track_dump = track_dump
        if not (math.isfinite(spin_us) and spin_us >= 0):
            raise ValueError(f"spin_us must be a number >= 0, got {spin_us!r}")
        self.spin_us = float(spin_us)
        root = _work_root()
        _sweep_stale(root)
        self.folder = tempfile.mkdtemp(prefix=f"{_PREFIX}{os.getpid()}-", dir=root)
        self._layout()
        self.proc: subprocess.Popen | None = None
        self.sock: socket.socket | None = None
        self.hello: P.Hello | None = None
        self.launches = 0
        self._spawned_at = 0.0
        self._buf = bytearray(65536)
        self._view = memoryview(self._buf)
        self._finalizer = weakref.finalize(self, _reap, None, None, self.folder)

    # ------------------------------------------------------------------ folders
    def _layout(self) -> None:
        root = Path(self.folder)
        self.lib = root / "lib"
        self.local = root / "local"
        self.race_file = root / "race.xml"
        self.log_file = root / "torcs.log"
        (self.lib / "drivers" / "mixgail").mkdir(parents=True)
        os.symlink(self.paths.lib / "modules", self.lib / "modules")
        os.symlink(self.paths.robot, self.lib / "drivers" / "mixgail" / "mixgail.so")
        self.config.write_files(self.local, self.race_file, self.category)

    def _env(self, fd: int) -> dict[str, str]:
        env = {k: v for k, v in os.environ.items() if not k.startswith("MIXGAIL_")}
        lib = str(self.paths.lib / "lib")
        env["LD_LIBRARY_PATH"] = lib + (":" + env["LD_LIBRARY_PATH"]
                                        if env.get("LD_LIBRARY_PATH") else "")
        env.update(self.config.robot_env())
        env["MIXGAIL_FD"] = str(fd)
        env["MIXGAIL_PARENT_PID"] = str(os.getpid())
        env["MIXGAIL_TIMEOUT"] = repr(self.controller_timeout)
        env["MIXGAIL_SPIN_US"] = repr(self.spin_us)
        if self.track_dump:
            env["MIXGAIL_TRACK_DUMP"] = self.track_dump
        return env

    # ------------------------------------------------------------------ life cycle
    @property
    def alive(self) -> bool:
        """Whether the child is running and the socket is open."""
        return self.proc is not None and self.sock is not None and self.proc.poll() is None

    def start(self) -> P.Hello:
        """Launch torcs-bin and wait for the robot's hello (:meth:`spawn` + :meth:`wait_hello`).

        Raises:
            TorcsLaunchError: the child exited or stayed silent past ``launch_timeout``.
        """
        self.spawn()
        return self.wait_hello()

    def spawn(self) -> None:
        """Start torcs-bin (killing a previous child) without waiting for it.

        Raises:
            TorcsLaunchError: the binary cannot be run.
        """
        self.kill()
        self.hello = None
        ours, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        cmd = [str(self.paths.bin), "-l", str(self.local), "-L", str(self.lib),
               "-D", f"{self.paths.data}/", "-r", str(self.race_file)]
        with open(self.log_file, "wb") as log:
            try:
                proc = subprocess.Popen(cmd, cwd=self.paths.data, env=self._env(theirs.fileno()),
                                        stdin=subprocess.DEVNULL, stdout=log,
                                        stderr=subprocess.STDOUT, pass_fds=(theirs.fileno(),),
                                        close_fds=True)
            except OSError as exc:
                ours.close()
                theirs.close()
                raise TorcsLaunchError(f"cannot run {self.paths.bin}: {exc}") from None
        theirs.close()  # the child holds its copy; EOF now means the child is gone
        self.proc, self.sock = proc, ours
        self.launches += 1
        self._spawned_at = time.monotonic()
        self._finalizer.detach()
        self._finalizer = weakref.finalize(self, _reap, proc, ours, self.folder)
        if self.cpu is not None:
            try:
                os.sched_setaffinity(proc.pid, {self.cpu})
            except OSError:
                pass  # the CPU went away (cgroup change): run unpinned

    def wait_hello(self) -> P.Hello:
        """Wait for the hello of the child started by :meth:`spawn`.

        The child's exit status says nothing (torcs-bin exits with 0 on most configuration
        errors), so both the socket and the child are polled until ``launch_timeout``.

        Raises:
            TorcsLaunchError: the child exited or stayed silent past ``launch_timeout``.
        """
        proc, ours = self.proc, self.sock
        if proc is None or ours is None:
            raise TorcsLaunchError("TORCS was not spawned")
        deadline = self._spawned_at + self.launch_timeout
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                self.kill()
                raise TorcsLaunchError(f"TORCS did not start within {self.launch_timeout:.0f} s"
                                       f"{self._log_tail()}")
            ready, _, _ = select.select([ours], [], [], min(left, 0.05))
            if ready:
                n = ours.recv_into(self._buf)
                if n == 0:
                    code = proc.poll()
                    self.kill()
                    raise TorcsLaunchError(f"TORCS exited during start (status {code})"
                                           f"{self._log_tail()}")
                try:
                    self.hello = P.parse_hello(bytes(self._view[:n]))
                except ValueError as exc:
                    self.kill()
                    raise TorcsLaunchError(str(exc)) from None
                break
            if proc.poll() is not None:
                code = proc.returncode
                self.kill()
                raise TorcsLaunchError(f"TORCS exited during start (status {code})"
                                       f"{self._log_tail()}")
        ours.settimeout(self.step_timeout)
        return self.hello

    def _log_tail(self, lines: int = 6) -> str:
        try:
            text = self.log_file.read_text(errors="replace").strip().splitlines()
        except OSError:
            return ""
        tail = [ln for ln in text if ln.strip()][-lines:]
        return (": " + " | ".join(tail)) if tail else ""

    def kill(self) -> None:
        """Kill and reap the child (if any) and close the socket."""
        proc, sock = self.proc, self.sock
        self.proc = self.sock = None
        if sock is not None:
            sock.close()
        if proc is not None:
            if proc.poll() is None:
                try:
                    proc.send_signal(signal.SIGKILL)
                except OSError:
                    pass
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:  # pragma: no cover - SIGKILL does not fail
                pass

    def close(self) -> None:
        """Ask the robot to quit, then make sure: kill, reap, remove the worker folder."""
        if self.sock is not None and self.proc is not None and self.proc.poll() is None:
            try:
                self.sock.send(P.QUIT)
                self.proc.wait(timeout=0.5)
            except (OSError, subprocess.TimeoutExpired):
                pass
        self.kill()
        self._finalizer()

    # ------------------------------------------------------------------ lockstep
    def send(self, message: bytes) -> None:
        """Send one command.

        Raises:
            TorcsFailure: the process is gone.
        """
        if self.sock is None:
            raise TorcsFailure("TORCS is not running")
        try:
            self.sock.send(message)
        except OSError as exc:
            raise TorcsFailure(f"TORCS is gone ({exc})") from None

    def recv_into(self, out: memoryview) -> None:
        """Receive the next reply into ``out`` (exactly one reply long).

        Raises:
            TorcsFailure: EOF (the process died), a timeout or a malformed reply.
        """
        if self.sock is None or self.hello is None:
            raise TorcsFailure("TORCS is not running")
        try:
            n = self.sock.recv_into(out)
        except socket.timeout:
            raise TorcsFailure(f"TORCS sent nothing for {self.step_timeout:.0f} s") from None
        except OSError as exc:
            raise TorcsFailure(f"TORCS is gone ({exc})") from None
        if n != self.hello.reply_size:
            raise TorcsFailure("TORCS closed the connection" if n == 0 else
                               f"bad reply of {n} bytes (expected {self.hello.reply_size})")

    def last_reply(self) -> memoryview:
        """The bytes of the last reply received by :meth:`recv`."""
        assert self.hello is not None
        return self._view[:self.hello.reply_size]

    def recv(self) -> memoryview:
        """The next reply (a view of an internal buffer, valid until the next call).

        Raises:
            TorcsFailure: EOF (the process died), a timeout or a malformed reply.
        """
        if self.sock is None or self.hello is None:
            raise TorcsFailure("TORCS is not running")
        try:
            n = self.sock.recv_into(self._buf)
        except socket.timeout:
            raise TorcsFailure(f"TORCS sent nothing for {self.step_timeout:.0f} s") from None
        except OSError as exc:
            raise TorcsFailure(f"TORCS is gone ({exc})") from None
        if n != self.hello.reply_size:
            code = self.proc.poll() if self.proc is not None else None
            raise TorcsFailure("TORCS closed the connection" if n == 0 else
                               f"bad reply of {n} bytes (expected {self.hello.reply_size})"
                               + (f"; exit status {code}" if code is not None else ""))
        return self._view[:n]
