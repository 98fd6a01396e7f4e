"""What the long-running commands print while they run: progress, Ctrl-C, nothing to do.

Progress is a sink of the run log (:class:`mixgail.progress.ConsoleProgress`), on stderr, so
that stdout keeps the commands' one-line results. ``-q/--quiet`` turns it off.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import typer

__all__ = [
    "file_stamp", "finished_message", "nothing_to_do", "quiet_nothing_to_train", "quiet_option",
    "report_interrupt",
]  # fmt: skip

QUIET_HELP = "No progress bar or progress lines (stderr)."


def quiet_option() -> bool:
    """The ``-q/--quiet`` option shared by train, expert, collect, experiment and demo."""
    return typer.Option(False, "-q", "--quiet", help=QUIET_HELP)


def checkpoint_env_steps(path: Path, kind: str) -> int | None:
    """The env steps a resumable checkpoint holds (None: no checkpoint there)."""
    if not path.exists():
        return None
    from mixgail.checkpoint import load_checkpoint

    return int(load_checkpoint(path, kind=kind)["env_steps"])


def interrupted_message(out: Path, checkpoint: Path, kind: str) -> str:
    """Where a Ctrl-C'd run stopped and how to go on, read from the run directory's files."""
    from mixgail.logging import logged_env_steps

    return f"interrupted at {logged_env_steps(out):,} env steps; {_how_to_go_on(checkpoint, kind)}"


def _how_to_go_on(checkpoint: Path, kind: str) -> str:
    """What works after a run stopped: --resume from its last checkpoint, or --force without one."""
    from mixgail.errors import MixgailError

    try:
        saved = checkpoint_env_steps(checkpoint, kind)
    except MixgailError:  # killed while writing it: the atomic write kept the old or nothing
        saved = None
    if saved is None:
        return "no checkpoint yet: rerun the same command with --force to start again"
    return f"the last checkpoint is at {saved:,}: rerun the same command with --resume"


@contextmanager
def report_interrupt(out: Path, checkpoint: Path, kind: str) -> Iterator[None]:
    """On Ctrl-C, print where the run stopped and how to go on, then let the interrupt through
    (Typer turns it into exit status 130). A full disk becomes one error line that says what
    works then: ``--resume`` from the last checkpoint, or ``--force`` when the disk filled
    before the first one (issue 31: it told the user to --resume, which then failed)."""
    import errno

    try:
        yield
    except KeyboardInterrupt:
        typer.echo(interrupted_message(out, checkpoint, kind), err=True)
        raise
    except OSError as exc:
        if exc.errno not in (errno.ENOSPC, errno.EDQUOT):
            raise
        from mixgail.errors import MixgailError

        where = f": {exc.filename}" if exc.filename else ""
        raise MixgailError(f"{exc.strerror or 'No space left on device'}{where}; free some space, then "
                           f"{_how_to_go_on(checkpoint, kind)}") from exc


def nothing_to_do(out: Path, done: int, steps: int) -> str:
    """The line of a --resume whose --steps are already done."""
    return f"nothing to do: {out} has {done:,} env steps, --steps {steps:,}"


@contextmanager
def quiet_nothing_to_train() -> Iterator[None]:
    """The trainers' "nothing to train" warning is for Python callers; the commands say it as
    their one-line result (:func:`nothing_to_do`)."""
    import warnings

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="nothing to train")
        yield


def file_stamp(path: Path) -> tuple[int, int] | None:
    """(inode, mtime in ns) of ``path``, None when absent: whether a command rewrote a file."""
    try:
        stat = path.stat()
    except FileNotFoundError:
        return None
    return stat.st_ino, stat.st_mtime_ns


def finished_message(out: Path, done: int, steps: int, unit: str = "env steps") -> str:
    """The line of a --resume at --steps that only wrote the final policy.pt the run lacked (a
    kill during that last write, or a run stopped at a checkpoint and given its --steps)."""
    return (f"finished: {out} is at {done:,} {unit}, --steps {steps:,}, and had no final policy.pt; "
            f"wrote {out / 'policy.pt'}")
