"""Dev and test stages: the seeds of everything an experiment makes, and the record that keeps
them apart.

Choose on dev, judge on test (docs/evaluation.md, "Stages"). A stage and a data draw fix every
seed an experiment uses:

============  ===========================  ==========================  ==========================
what          dev, draw d                  test, draw d                demo, draw d
============  ===========================  ==========================  ==========================
expert data   1000 + 10,000 d              101,000 + 10,000 d          201,000 + 10,000 d
PPO expert    1000 + 10,000 d              101,000 + 10,000 d          201,000 + 10,000 d
expert choice 1,000,000 (d = 0);           105,000 + 10,000 d          205,000 + 10,000 d
              5000 + 10,000 d (d > 0)
negative PPO  2000 + 10,000 d              102,000 + 10,000 d          202,000 + 10,000 d
negative data 3000 + 10,000 d              103,000 + 10,000 d          203,000 + 10,000 d
training      0, 1, ... (d = 0);           100,500 + 10,000 d, ...     200,500 + 10,000 d, ...
              500 + 10,000 d, ... (d > 0)
evaluation    1,000,000 ... (every draw)   2,000,000 ... (every draw)  3,000,000 ... (every draw)
============  ===========================  ==========================  ==========================

Dev draw 0 is what every experiment ran before stages existed (the data seeds 1000 / 2000 /
3000 of :mod:`mixgail.experiments.datasets`, training seeds from 0, the env's evaluation
protocol), so every published run is a dev run and stays valid as one. A test draw shares no
seed with any dev draw: other data (the under-trained PPO that makes the negatives is trained
again, so its chosen checkpoint may differ, as on another host), other training seeds, and a
second block of evaluation episodes that no dev run plays. Within a stage all draws share the
evaluation block, so their runs are scored on the same episodes and can be pooled. Training
seeds stay below 500 per draw, so a run's env resets (seed + sub-env index) and its
conditional-eta start states (seed + 50,000) stay inside its own stage's range.

An experiment directory records its stage in ``stage.json`` and its data directory in
``data/draw.json``; a directory without them holds dev draw 0. :func:`claim_stage` refuses to
put a run of one stage or draw where another's runs or data are, which is how a test run can
never reuse dev data, dev seeds or dev evaluation episodes.

The demo stage is ``mixgail demo``'s (mixgail/experiments/demo.py, its draw 0): seeds and a
block of evaluation episodes that neither a dev run (every choice of a default) nor a test run
(the protocol's judgement, docs/results/protocol.md) uses, so the main job shows fresh runs
rather than the runs that chose its settings, without spending the protocol's test draws.
``--stage`` (``mixgail experiment``) names :data:`STAGES`; the demo stage is not one of them.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mixgail.errors import MixgailError
from mixgail.evaluation import EVAL_SEED

STAGES = ("dev", "test")
"""The stages of ``mixgail experiment --stage``."""
DEMO_STAGE = "demo"
"""The stage of ``mixgail demo``'s runs (the module docstring)."""
STAGE_FILE = "stage.json"
"""In an experiment directory: its stage, draw, seeds and (test) protocol."""
DRAW_FILE = "draw.json"
"""In an experiment's data directory: the stage and draw its datasets were made for."""
MAX_DRAWS = 5
"""Draws per stage (0..4): the seed blocks above stay disjoint up to there."""
MAX_TRAIN_SEEDS = 500
"""Training seeds per draw (see the module docstring)."""
_DRAW_STRIDE = 10_000
_STAGE_BASE = {"dev": 0, "test": 100_000, DEMO_STAGE: 200_000}
_EVAL_SEED = {"dev": EVAL_SEED, "test": 2 * EVAL_SEED, DEMO_STAGE: 3 * EVAL_SEED}


@dataclass(frozen=True)
class Draw:
    """One data draw of a stage: which seeds its data, training runs and evaluations use."""

    stage: str = "dev"
    index: int = 0

    def __post_init__(self) -> None:
        if self.stage not in _STAGE_BASE:
            raise MixgailError(f"--stage must be one of {', '.join(STAGES)}, got {self.stage!r}")
        if not isinstance(self.index, int) or isinstance(self.index, bool) or not 0 <= self.index < MAX_DRAWS:
            raise MixgailError(f"--draw must be an int in 0..{MAX_DRAWS - 1}, got {self.index!r}")

    @property
    def _base(self) -> int:
        return _STAGE_BASE[self.stage] + _DRAW_STRIDE * self.index

    @property
    def expert_seed(self) -> int:
        """Collection seed of the expert demonstrations (and the PPO expert's training seed)."""
        return self._base + 1000

    @property
    def negative_ppo_seed(self) -> int:
        """Training seed of the under-trained PPO run whose checkpoints make the negatives."""
        return self._base + 2000

    @property
    def negative_seed(self) -> int:
        """Collection seed of the negative demonstrations."""
        return self._base + 3000

    @property
    def expert_choice_seed(self) -> int:
        """First reset seed of the episodes on which a PPO expert's best checkpoint is chosen:
        the draw's own block (base + 5,000 ...), so that no choice, not even the expert's, is made
        on the stage's evaluation episodes; dev draw 0 keeps the env's protocol, as it always had."""
        return EVAL_SEED if self._base == 0 else self._base + 5000

    @property
    def first_train_seed(self) -> int:
        """The first training seed (``--seed``) of the draw's runs; seed k is this + k."""
        return 0 if self._base == 0 else self._base + 500

    @property
    def eval_seed(self) -> int:
        """First reset seed of the stage's evaluation episodes (``eval_seed`` in a run's config)."""
        return _EVAL_SEED[self.stage]

    def train_seeds(self, count: int) -> range:
        """The training seeds of ``count`` runs per method."""
        if not 0 < count <= MAX_TRAIN_SEEDS:
            raise MixgailError(f"seeds must be in 1..{MAX_TRAIN_SEEDS} per draw, got {count}")
        return range(self.first_train_seed, self.first_train_seed + count)

    @property
    def name(self) -> str:
        """``dev draw 0``, ``test draw 2``."""
        return f"{self.stage} draw {self.index}"

    def to_dict(self) -> dict[str, Any]:
        return {
            "stage": self.stage, "draw": self.index,
            "seeds": {"expert": self.expert_seed, "negative_ppo": self.negative_ppo_seed,
                      "negative": self.negative_seed, "first_train": self.first_train_seed,
                      "eval": self.eval_seed},
        }  # fmt: skip

    @classmethod
    def from_dict(cls, d: Any, where: str) -> Draw:
        try:
            draw = cls(str(d["stage"]), d["draw"])
        except (TypeError, KeyError):
            raise MixgailError(f"{where}: not a stage record (needs 'stage' and 'draw')") from None
        if d.get("seeds", draw.to_dict()["seeds"]) != draw.to_dict()["seeds"]:
            raise MixgailError(f"{where}: its seeds are not those of {draw.name}")
        return draw


DEV = Draw()
"""Dev draw 0: every experiment made before stages existed."""
DEMO = Draw(DEMO_STAGE, 0)
"""The draw of ``mixgail demo``: data, training seeds and evaluation episodes no selection used."""


def stage_of_eval_seed(first_seed: int) -> str:
    """The stage whose evaluation block starts at ``first_seed`` ("other" for neither)."""
    return next((stage for stage, seed in _EVAL_SEED.items() if seed == first_seed), "other")


def _read(path: Path) -> dict[str, Any] | None:
    try:
        record = json.loads(path.read_text())
    except FileNotFoundError:
        return None
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise MixgailError(f"{path}: not readable as JSON ({exc})") from None
    if not isinstance(record, dict):
        raise MixgailError(f"{path}: not a stage record")
    return record


def recorded_draw(directory: Path, file: str = STAGE_FILE) -> Draw | None:
    """The draw recorded in ``directory/file``; None when there is none."""
    record = _read(Path(directory) / file)
    return None if record is None else Draw.from_dict(record, str(Path(directory) / file))


def stage_record(directory: Path) -> dict[str, Any] | None:
    """``directory/stage.json`` as written (stage, draw, seeds, protocol); None without one."""
    return _read(Path(directory) / STAGE_FILE)


def _holds_runs(directory: Path) -> bool:
    """Runs at ``<method>/seed_*`` or ``<folder>/<method>/seed_*`` (a published ``runs/``), not
    counting a nested experiment that records its own stage (the demo's ``quick/`` under
    ``runs/demo``: its runs are its own, and its stage.json says whose)."""
    if any(directory.glob("*/seed_*/config.json")):
        return True
    return any(not (config.parents[2] / STAGE_FILE).exists() for config in directory.glob("*/*/seed_*/config.json"))


def check_stage(out: Path, draw: Draw, protocol: dict[str, Any] | None = None) -> None:
    """Refuse ``draw`` where ``out`` holds another stage's or draw's runs or data; writes nothing.

    Raises:
        MixgailError: ``out`` or its data directory holds another stage or draw (a directory
            without a record holds dev draw 0 when it has runs or data), or a test-stage
            record names another protocol.
    """
    out = Path(out)
    data = out / "data"
    existing = recorded_draw(out)
    if existing is None and (_holds_runs(out) or (data.is_dir() and any(data.iterdir()))):
        existing = DEV  # made before stages existed
    data_draw = recorded_draw(data, DRAW_FILE)
    if data_draw is None and data.is_dir() and any(p.name != DRAW_FILE for p in data.iterdir()):
        data_draw = DEV
    for where, held in ((out, existing), (data, data_draw)):
        if held is not None and held != draw:
            raise MixgailError(f"{where} holds {held.name}'s runs or data, not {draw.name}'s; use another --out")
    if existing is not None and draw.stage == "test":
        held_protocol = (stage_record(out) or {}).get("protocol")
        if held_protocol != protocol:
            raise MixgailError(f"{out} was run under another protocol ({_protocol_text(held_protocol)}); "
                               f"this run names {_protocol_text(protocol)}: use another --out")


def claim_stage(out: Path, draw: Draw, protocol: dict[str, Any] | None = None) -> None:
    """:func:`check_stage`, then record ``draw`` (and, for a test draw, ``protocol``) in ``out``
    and its data directory where they hold no record yet."""
    out = Path(out)
    data = out / "data"
    check_stage(out, draw, protocol)
    from mixgail.checkpoint import atomic_write_text  # it imports torch, which --help must not

    out.mkdir(parents=True, exist_ok=True)
    data.mkdir(parents=True, exist_ok=True)
    if recorded_draw(out) is None:
        atomic_write_text(out / STAGE_FILE, json.dumps({**draw.to_dict(), "protocol": protocol}, indent=2) + "\n")
    if recorded_draw(data, DRAW_FILE) is None:
        atomic_write_text(data / DRAW_FILE, json.dumps(draw.to_dict(), indent=2) + "\n")


def _protocol_text(protocol: dict[str, Any] | None) -> str:
    if not protocol:
        return "none"
    return f"{protocol.get('file')} at {str(protocol.get('commit'))[:10]}"
