"""Run logging: ``progress.csv`` (one row per iteration), TensorBoard scalars, ``config.json``.

Stats are flat dicts keyed with a prefix: ``rollout/``, ``policy/``, ``critic/<name>/``,
``reward/<name>/``, ``disc/``, ``time/``, ``eval/``.

Column policy of progress.csv: the columns are those of the first row (or ``columns`` given up
front), in order. A later row may omit keys (the cell stays empty). A later row with a *new*
key (say ``rollout/ep_progress``, which appears once the first episode has finished) extends
the table: the new column is appended and the file is rewritten atomically with empty cells
in the earlier rows, so progress.csv always stays one rectangular table with one header.
``time/`` columns hold wall-clock figures and are the only ones that differ between two runs
with the same seed.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import asdict, is_dataclass
from pathlib import Path
from typing import Any

from mixgail.checkpoint import atomic_write_text

TIME_PREFIX = "time/"
"""Prefix of wall-clock columns (excluded when comparing runs for determinism)."""


def _jsonable(value: Any) -> Any:
    if is_dataclass(value) and not isinstance(value, type):
        return _jsonable(asdict(value))
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if hasattr(value, "item") and callable(value.item):  # numpy / torch scalars
        return value.item()
    return value


def write_config(path: str | os.PathLike, config: Any) -> None:
    """Write a (dataclass or dict) config as indented JSON, atomically."""
    atomic_write_text(path, json.dumps(_jsonable(config), indent=2, sort_keys=False) + "\n")


class RunLogger:
    """Appends stats rows to ``out_dir/progress.csv`` and ``out_dir/tb`` (TensorBoard).

    Args:
        out_dir: the run directory (created if needed).
        columns: initial CSV columns (optional; default: the keys of the first row, in order).
        tensorboard: also write TensorBoard scalars.
        append: continue an existing progress.csv (resume) instead of starting a new one.
        sinks: callables given every logged row after it is written, e.g. a
            :class:`mixgail.progress.ConsoleProgress` (the console is a sink of the run log).
    """

    def __init__(
        self,
        out_dir: str | os.PathLike,
        columns: list[str] | None = None,
        tensorboard: bool = True,
        append: bool = False,
        sinks: Sequence[Callable[[dict[str, Any]], None]] = (),
    ) -> None:
        self.sinks = list(sinks)
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.csv_path = self.out_dir / "progress.csv"
        self.columns: list[str] = list(columns) if columns is not None else []
        # Rows are kept (as CSV cells) so that a new column can rewrite the file; progress
        # files are a few thousand rows at most.
        self._rows: list[dict[str, str]] = []
        if append and self.csv_path.exists():
            with open(self.csv_path, newline="") as fh:
                reader = csv.DictReader(fh)
                self._rows = list(reader)
                for name in reader.fieldnames or []:
                    if name not in self.columns:
                        self.columns.append(name)
        self._rewrite()
        self._tb = None
        if tensorboard:
            from torch.utils.tensorboard import SummaryWriter

            self._tb = SummaryWriter(log_dir=str(self.out_dir / "tb"))

    def _rewrite(self) -> None:
        """Rewrite progress.csv (header + all rows) atomically and reopen it for appending."""
        if getattr(self, "_fh", None) is not None and not self._fh.closed:
            self._fh.close()
        buffer = io.StringIO()
        writer = csv.DictWriter(buffer, fieldnames=self.columns, restval="")
        if self.columns:
            writer.writeheader()
            writer.writerows(self._rows)
        atomic_write_text(self.csv_path, buffer.getvalue())
        self._fh = open(self.csv_path, "a", newline="")
        self._writer = csv.DictWriter(self._fh, fieldnames=self.columns, restval="")

    def write_config(self, config: Any) -> None:
        """Write the full resolved config to ``out_dir/config.json`` (atomically)."""
        write_config(self.out_dir / "config.json", config)

    def log(self, stats: dict[str, float], step: int) -> None:
        """Append one row (flushed immediately) and the TensorBoard scalars at ``step``."""
        row = {k: _format(v) for k, v in stats.items()}
        new = [k for k in stats if k not in self.columns]
        self._rows.append(row)
        if new:
            self.columns.extend(new)
            self._rewrite()  # includes this row
        else:
            self._writer.writerow(row)
            self._fh.flush()
        if self._tb is not None:
            for key, value in stats.items():
                if isinstance(value, (int, float)) and math.isfinite(value):
                    self._tb.add_scalar(key, value, global_step=step)
        for sink in self.sinks:
            sink(stats)

    def close(self) -> None:
        """Flush and close the files."""
        if not self._fh.closed:
            self._fh.close()
        if self._tb is not None:
            self._tb.close()
            self._tb = None

    def __enter__(self) -> RunLogger:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _format(value: Any) -> Any:
    """CSV cell: floats with full precision (repr), everything else as is."""
    if isinstance(value, float):
        return repr(value)
    return value


def read_progress(path: str | os.PathLike) -> list[dict[str, str]]:
    """The rows of a progress.csv as dicts of strings."""
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def logged_env_steps(run_dir: str | os.PathLike) -> int:
    """Env steps of the last row of a run's progress.csv (0 if none yet or unreadable)."""
    path = Path(run_dir) / "progress.csv"
    try:
        with path.open(newline="") as f:
            last = None
            for last in csv.DictReader(f):
                pass
        return int(float(last["env_steps"])) if last else 0
    except (OSError, KeyError, ValueError, TypeError, csv.Error):
        return 0
