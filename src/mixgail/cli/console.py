"""What the long-running commands print while they run: progress, Ctrl-C, nothing to do.

Progress is a sink of the run log (:class:`mixgail.progress.ConsoleProgress`), on stderr, so
that stdout keeps the commands' one-line results. ``-q/--quiet`` turns it off.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import typer

from mixgail.progress import console_progress, pairs_sink

__all__ = ["console_progress", "pairs_sink", "quiet_option", "report_interrupt", "nothing_to_do"]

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
    from mixgail.errors import MixgailError
    from mixgail.logging import logged_env_steps

    stopped = f"interrupted at {logged_env_steps(out):,} env steps"
    try:
        saved = checkpoint_env_steps(checkpoint, kind)
    except MixgailError:  # killed while writing it: the atomic write kept the old or nothing
        saved = None
    if saved is None:
        return f"{stopped}; no checkpoint yet: rerun the same command with --force to start again"
    return f"{stopped}; the last checkpoint is at {saved:,}: rerun the same command with --resume"


@contextmanager
def report_interrupt(out: Path, checkpoint: Path, kind: str) -> Iterator[None]:
    """On Ctrl-C, print where the run stopped and how to go on, then let the interrupt through
    (Typer turns it into exit status 130)."""
    try:
        yield
    except KeyboardInterrupt:
        typer.echo(interrupted_message(out, checkpoint, kind), err=True)
        raise


def nothing_to_do(out: Path, done: int, steps: int) -> str:
    """The line of a --resume whose --steps are already done."""
    return f"nothing to do: {out} has {done:,} env steps, --steps {steps:,}"
