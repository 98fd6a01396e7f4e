"""Console progress: a sink of the run log (the rows RunLogger writes), never of loop locals.

On a terminal it is a rich progress bar with ETA; elsewhere (CI, nohup, a pipe) one compact
line on stderr at most every ``interval_s`` seconds or every 10% of the budget, plus the last
row. The CLI turns it on (``-q/--quiet`` off); the Python API stays quiet unless given one.

    progress = ConsoleProgress(total=100_000, label="gail")
    logger = RunLogger(out_dir, sinks=[progress])   # every logged row goes to progress(row)
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, TextIO

__all__ = ["ConsoleProgress", "console_progress", "format_duration", "pairs_sink"]


def format_duration(seconds: float) -> str:
    """``95`` -> ``1m35s``; ``3725`` -> ``1h02m``."""
    if not math.isfinite(seconds) or seconds < 0:
        return "?"
    s = int(round(seconds))
    if s < 60:
        return f"{s}s"
    if s < 3600:
        return f"{s // 60}m{s % 60:02d}s"
    return f"{s // 3600}h{(s % 3600) // 60:02d}m"


def _finite(row: dict[str, Any], key: str) -> float | None:
    try:
        value = float(row[key])
    except (KeyError, TypeError, ValueError):
        return None
    return value if math.isfinite(value) else None


class ConsoleProgress:
    """Shows how far a run is, fed one logged row at a time (``progress(row)``).

    Args:
        total: the budget, in ``unit`` (e.g. env steps).
        label: what runs (shown first).
        key: the row's counter column (``env_steps``; ``pairs`` for collection).
        unit: the counter's name in the output.
        stream: where to write (default stderr).
        tty: force the bar (True) or the line log (False); default: ``stream.isatty()``.
        interval_s: at most one line per this many seconds in the line log (besides every 10%).
    """

    def __init__(
        self,
        total: int,
        label: str = "",
        *,
        key: str = "env_steps",
        unit: str = "env steps",
        stream: TextIO | None = None,
        tty: bool | None = None,
        interval_s: float = 30.0,
    ) -> None:
        self.total = max(int(total), 1)
        self.label = label
        self.key = key
        self.unit = unit
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)()) if tty is None else tty
        self.interval_s = interval_s
        self._first: tuple[float, float] | None = None  # (time, count) of the first row
        self._last_line = -math.inf
        self._last_decile = -1
        self._done = 0.0
        self._stats: dict[str, float] = {}
        self._bar: Any = None
        self._task: Any = None

    # ------------------------------------------------------------------ the sink
    def __call__(self, row: dict[str, Any]) -> None:
        count = _finite(row, self.key)
        if count is None:
            return
        now = time.monotonic()
        if self._first is None:
            self._first = (now, count)
        self._done = count
        for key, name in (("scaled_performance", "scaled"), ("eval_return", "return"), ("eta", "eta"),
                          ("time/sps", "sps")):
            value = _finite(row, key)
            if value is not None:
                self._stats[name] = value
        if self.tty:
            self._draw_bar()
            return
        decile = int(10 * min(count, self.total) / self.total)
        if now - self._last_line >= self.interval_s or decile > self._last_decile or count >= self.total:
            self._last_line, self._last_decile = now, decile
            print(self.line(now), file=self.stream, flush=True)

    def eta_s(self, now: float | None = None) -> float:
        """Seconds left at the rate since the first row (nan before two rows)."""
        if self._first is None:
            return math.nan
        t0, c0 = self._first
        elapsed = (now if now is not None else time.monotonic()) - t0
        if self._done <= c0 or elapsed <= 0:
            return math.nan
        return max(self.total - self._done, 0) * elapsed / (self._done - c0)

    def _details(self) -> str:
        parts = []
        if "scaled" in self._stats:
            parts.append(f"scaled {self._stats['scaled']:.3f}")
        elif "return" in self._stats:
            parts.append(f"return {self._stats['return']:.4g}")
        if "eta" in self._stats:
            parts.append(f"eta {self._stats['eta']:.3g}")
        if "sps" in self._stats:
            parts.append(f"{self._stats['sps']:,.0f} sps")
        return ", ".join(parts)

    def line(self, now: float | None = None) -> str:
        """The compact log line, e.g. ``gail: 12,288/100,000 env steps (12%), scaled 0.412,
        eta 0.9, 5,120 sps, ETA 2m13s``."""
        pct = 100 * min(self._done, self.total) / self.total
        head = f"{self.label}: " if self.label else ""
        details = self._details()
        return (f"{head}{self._done:,.0f}/{self.total:,} {self.unit} ({pct:.0f}%)"
                + (f", {details}" if details else "") + f", ETA {format_duration(self.eta_s(now))}")

    def _draw_bar(self) -> None:
        if self._bar is None:
            from rich.console import Console
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

            self._bar = Progress(
                TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TextColumn(self.unit),
                TimeRemainingColumn(), TextColumn("{task.fields[details]}"),
                console=Console(file=self.stream), transient=False,
            )
            self._task = self._bar.add_task(self.label or "", total=self.total, details="")
            self._bar.start()
        self._bar.update(self._task, completed=min(self._done, self.total), details=self._details())

    def close(self) -> None:
        """Stop the bar (it stays on screen); the line log needs nothing."""
        if self._bar is not None:
            self._bar.stop()
            self._bar = None

    def __enter__(self) -> ConsoleProgress:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@contextmanager
def console_progress(total: int, label: str, quiet: bool, **kwargs: object) -> Iterator[ConsoleProgress | None]:
    """A ConsoleProgress on stderr, closed at the end; None when ``quiet``."""
    if quiet:
        yield None
        return
    progress = ConsoleProgress(total, label, **kwargs)  # type: ignore[arg-type]
    try:
        yield progress
    finally:
        progress.close()


def pairs_sink(progress: ConsoleProgress | None) -> Callable[[int, int], None] | None:
    """The ``progress(pairs_kept, env_steps)`` callback of data collection, as a row sink."""
    if progress is None:
        return None
    return lambda pairs, env_steps: progress({"pairs": pairs, "env_steps": env_steps})
