"""Twin runs: two columns of one experiment whose runs are the same run.

A column's run is fixed by its config: settings, data, seed, budget, evaluation episodes. Its
label only names it. Where two columns resolve to the same config but for the label (the verdict
preset's GAIL and GAIL (tuned) once the tuning chose the defaults' point,
docs/results/protocol.md), training both would spend the budget twice on a run whose every byte
is already known (training is deterministic given the config: docs/evaluation.md, section 5).
The experiment trains the first column's run and gives the twin a copy of it, relabelled, with
``twin_of.json`` naming the run it copies, so that nothing reads a copy as an independent run.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from mixgail.checkpoint import atomic_write_text, load_checkpoint, save_checkpoint
from mixgail.experiments.sweep import RunSpec, is_done
from mixgail.outputs import temp_sibling

TWIN_FILE = "twin_of.json"
"""In a twin's run directory: the run it is a copy of, and why."""
LABEL_HOLDERS = ("config", "metadata")
"""Entries of a run's checkpoint files whose ``label`` names the column (mixgail/checkpoint.py)."""


def _identity(spec: RunSpec) -> str:
    return json.dumps({k: v for k, v in spec.config.items() if k != "label"}, sort_keys=True, default=str)


def find_twins(specs: Sequence[RunSpec]) -> dict[str, RunSpec]:
    """{run_dir of a twin: the spec of the run it repeats}: each spec whose config equals an
    earlier spec's but for the label (and whose kind is the same) maps to that earlier spec."""
    first: dict[tuple[str, str], RunSpec] = {}
    twins: dict[str, RunSpec] = {}
    for spec in specs:
        key = (spec.kind, _identity(spec))
        if key in first:
            twins[spec.run_dir] = first[key]
        else:
            first[key] = spec
    return twins


def started(run_dir: str | Path) -> bool:
    """Whether ``run_dir`` holds any file of a run (then it is resumed as it is, never copied over)."""
    path = Path(run_dir)
    return path.is_dir() and any(path.iterdir())


def _relabel_checkpoint(path: Path, label: str) -> None:
    state = load_checkpoint(path)
    changed = False
    for holder in LABEL_HOLDERS:
        entry = state.get(holder)
        if isinstance(entry, dict) and "label" in entry:
            entry["label"] = label
            changed = True
    if changed:
        state.pop("mixgail_checkpoint", None)  # save_checkpoint writes the format marker again
        save_checkpoint(path, state)


def copy_twin(source: RunSpec, twin: RunSpec) -> None:
    """Make ``twin.run_dir`` a copy of the finished run ``source.run_dir``, labelled as ``twin``.

    The copy is built in a temporary sibling and renamed into place, so an interrupted copy
    leaves no half run; ``twin.run_dir`` must not exist yet or be empty."""
    src, dest = Path(source.run_dir), Path(twin.run_dir)
    label = str(twin.config.get("label", ""))
    tmp = Path(temp_sibling(dest))
    shutil.copytree(src, tmp)
    try:
        config_path = tmp / "config.json"
        config: dict[str, Any] = json.loads(config_path.read_text())
        config["label"] = label
        atomic_write_text(config_path, json.dumps(config, indent=2) + "\n")
        for name in ("checkpoint.pt", "policy.pt"):
            if (tmp / name).exists():
                _relabel_checkpoint(tmp / name, label)
        note = {"run": str(src), "label": source.config.get("label", ""),
                "why": "the same config but for the label, so the same run (mixgail/experiments/twins.py)"}
        atomic_write_text(tmp / TWIN_FILE, json.dumps(note, indent=2) + "\n")
        if dest.exists():
            dest.rmdir()  # empty, by the caller's check
        dest.parent.mkdir(parents=True, exist_ok=True)
        tmp.rename(dest)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def split_twins(specs: Sequence[RunSpec]) -> tuple[list[RunSpec], list[tuple[RunSpec, RunSpec]]]:
    """(the specs to train, [(source, twin)] to copy after training): a twin already started or
    finished in its own directory trains (or is skipped) as any run; the rest are copied."""
    twins = find_twins(specs)
    train, copies = [], []
    for spec in specs:
        source = twins.get(spec.run_dir)
        if source is None or started(spec.run_dir):
            train.append(spec)
        else:
            copies.append((source, spec))
    return train, copies


def fill_twins(copies: Sequence[tuple[RunSpec, RunSpec]]) -> list[str]:
    """Copy each finished source into its twin; the twins' run_dirs whose source did not finish."""
    missing = []
    for source, twin in copies:
        if is_done(source.run_dir):
            copy_twin(source, twin)
        else:
            missing.append(twin.run_dir)
    return missing
