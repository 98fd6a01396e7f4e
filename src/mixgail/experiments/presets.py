"""The paper's experiments as presets: which methods, which data sizes, which budget.

Data sizes (state-action pairs) are the paper's, scaled to the env. The paper used two scales:
TORCS (Tables I-II: GAIL 48,798 expert pairs) and the RC car (Table III: GAIL 4,510). Each env
has a base, the GAIL expert-pair count it plays the role of (``base_pairs`` in its profile,
:mod:`mixgail.envs.profiles`, as are its budgets and training defaults):

    mixgail/RCCar-v0   4,510   (the RC car experiment)
    mixgail/Racing-v0  12,200  (the TORCS experiments, at a quarter of their size)
    mixgail/Torcs-v0   12,200
    any other env      4,510

and every count of a table is multiplied by base / (that table's own GAIL count), rounded.
So Table III on RCCar-v0 uses exactly 4,510 vs 2,255 + 2,255, Table I on Racing-v0 12,200 vs
6,147 + 6,085, and Table I on RCCar-v0 4,510 vs 2,272 + 2,249.

Why a quarter for the racing envs: 12,200 pairs are six full 100 s drives of Racing-v0, which
cover its circuit many times over, and exact CoR costs |s_E| + |s_N| kernel evaluations per
rollout state, so the TORCS-size sets (48,927 states) would make a MixGAIL iteration several
times slower than a GAIL one (bench/mixgail_iteration.py). ``pairs=`` (``mixgail experiment
--pairs N``) sets the base instead: ``--pairs 48798`` gives Table I and II at the paper's own
TORCS sizes (48,798 vs 24,588 + 24,339; Table II's ratios over 48,927), best with the sub-linear
CoR (``--set cor_method=knn``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, fields, replace
from typing import Any

from mixgail.envs.profiles import ProfileTable, env_profile
from mixgail.errors import MixgailError
from mixgail.experiments.searches import SearchEntry
from mixgail.trainers.config import PAPER_SETTINGS, AdversarialConfig, UNUSED_FIELDS

PAPER_TORCS_GAIL_PAIRS = 48_798
PAPER_RC_GAIL_PAIRS = 4_510
PAPER_MG_EXPERT, PAPER_MG_NEGATIVE = 24_588, 24_339  # Table I's MixGAIL data (TORCS)

# The per-env numbers live in each env's profile (mixgail.envs.profiles, declared next to its
# registration in mixgail.envs); these tables are views of them, kept for code that reads or
# patches them.
ENV_BASE_PAIRS = ProfileTable("base_pairs")
"""GAIL's expert-pair count per env, the base every data size scales from (default 4,510)."""

DEFAULT_STEPS = ProfileTable("default_steps")
"""Env-step budget per run when ``--steps`` is not given (default 500,000)."""

DEFAULT_TRAIN = ProfileTable("train_defaults")
"""Training defaults per env, merged under each method's own overrides. Evaluation is the
env's protocol (10 fixed episodes; mixgail.evaluation) for every preset."""

NEGATIVE_TRAIN_STEPS = ProfileTable("negative_train_steps")
"""Budget of the short PPO run whose under-trained checkpoints drive the negative demos
(default 100,000)."""

EXPERT_TRAIN_STEPS = ProfileTable("expert_train_steps")
"""Envs without a scripted driver: the budget of the PPO expert (``mixgail expert``'s preset
for the env) whose best-evaluated policy makes the expert data, as the paper's TORCS expert
(default 1,000,000)."""

NEGATIVE_CRITERION = ProfileTable("negative_criterion")
"""How negative episodes are selected per env (default ``crashed_only``: a crash, or any
termination before the time limit on envs that report no crash flag)."""

GENERIC_STEPS = 500_000
"""The budget of a preset run on an env whose profile sets none and whose expert's run cannot
size one (a scripted or given expert; mixgail/experiments/budget.py)."""

TASK_SIZED = 0
"""``Preset.steps`` of an env whose profile sets no budget, when no ``steps`` were given: the
experiment sizes it from the PPO expert's run before any run starts (mixgail/experiments/budget.py)."""


@dataclass(frozen=True)
class Negatives:
    """Which negatives a column learns from: the failing checkpoint of the under-trained PPO run
    (``choice``: late, middle, early; mixgail/experiments/datasets.py ``choose_negative``) and
    the crash window (``window``: each failure's last K steps; None: whole episodes)."""

    choice: str = "late"
    window: int | None = None

    @property
    def tag(self) -> str:
        """A file-name part: ``early``, ``late_w25``."""
        return self.choice + (f"_w{self.window}" if self.window is not None else "")


@dataclass(frozen=True)
class MethodSpec:
    """One column of a table: a method with its data sizes and config overrides."""

    label: str
    algo: str
    expert_pairs: int
    negative_pairs: int = 0
    overrides: dict[str, Any] = field(default_factory=dict)
    search: tuple[SearchEntry, ...] = ()
    """The tuning that chose some of ``overrides`` (``--tuned``; mixgail/experiments/searches.py)."""
    tuned_from: str | None = ""
    """Whose choice ``--tuned`` gives this column: "" its own label's, another label's (the
    verdict's "GAIL (tuned)" takes "GAIL"'s), or None: never tuned (a defaults column)."""
    negatives: Negatives | None = None
    """This column's own negatives (the "when" preset's columns); None: the preset's
    (``Preset.negative_source``, ``Preset.negative_window``)."""

    @property
    def slug(self) -> str:
        """A directory name for the method."""
        keep = "".join(c if c.isalnum() else "-" for c in self.label.lower())
        return "-".join(part for part in keep.split("-") if part)


@dataclass(frozen=True)
class Preset:
    name: str
    title: str
    env: str
    methods: tuple[MethodSpec, ...]
    steps: int
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    """Env constructor arguments shared by the data and every run."""
    expert_train_steps: int | None = None
    """The PPO expert's budget on an env without a scripted driver (None: the env profile's,
    ``EXPERT_TRAIN_STEPS``)."""
    negative_source: str = "late"
    """Which failing checkpoint of the under-trained PPO run makes the negatives: ``late`` (the
    furthest-driving one), ``middle``, ``early`` or a policy checkpoint's path
    (``--negative-source``, mixgail/experiments/datasets.py ``choose_negative``)."""
    negative_window: int | None = None
    """Keep only the last K steps of each failure in the negative set (``--negative-window``, the
    "when" study's crash windows; None: whole failing episodes, as the paper)."""
    expert_source: str = "auto"
    """What makes the expert data: ``auto`` (the env profile's), ``scripted``, ``ppo`` or a policy
    checkpoint's path (``--expert-source``, mixgail/experiments/datasets.py)."""
    tuned_preset: str = ""
    """The preset whose tuning.json ``--tuned`` takes ("": this preset's own name)."""
    tuned: bool = False
    """Whether ``--tuned`` gave the tuned columns their settings (the verdict needs it)."""
    grad_steps: int | None = None
    """The offline columns' budget in gradient steps (``--grad-steps``; None: each method's own
    default). ``steps`` is the online columns' env-step budget; an offline column takes none."""

    def __post_init__(self) -> None:
        if not self.tuned_preset:
            object.__setattr__(self, "tuned_preset", self.name)

    @property
    def own_negatives(self) -> Negatives:
        """The negatives of a column that names none (``--negative-source``, ``--negative-window``)."""
        return Negatives(self.negative_source, self.negative_window)

    def negatives_of(self, method: MethodSpec) -> Negatives:
        """The negatives ``method``'s column learns from."""
        return method.negatives or self.own_negatives


PRESETS = ("table1", "table2", "table3", "matrix", "verdict", "when", "baselines")

OFFLINE_LABELS = {"bc": "BC", "dwbc": "DWBC", "safedice": "SafeDICE"}
"""The column label of an offline method (its config.json has no label field, so the report
names its column by its algo: mixgail/experiments/report.py ``read_run``); a method not listed
(a plugin) is named by its algo."""


def is_offline(algo: str) -> bool:
    """Whether ``algo`` is an offline method (:data:`~mixgail.trainers.offline_methods.OFFLINE_METHODS`:
    its budget counts gradient steps and it takes no env step to learn)."""
    from mixgail.trainers.offline_methods import OFFLINE_METHODS

    return algo in OFFLINE_METHODS


def offline_label(algo: str) -> str:
    """The label of offline method ``algo``'s column (:data:`OFFLINE_LABELS`, else the algo)."""
    return OFFLINE_LABELS.get(algo, algo)


def offline_fields(algo: str) -> set[str]:
    """The config fields of offline method ``algo`` (the settings its runs read)."""
    from mixgail.trainers.offline_methods import OFFLINE_METHODS

    return {f.name for f in fields(OFFLINE_METHODS[algo].config)}


def method_roles(algo: str) -> tuple[str, ...]:
    """The dataset roles ``algo`` takes (``expert``, ``negative``, ``unlabelled``), online or offline."""
    from mixgail.trainers.factories import method_spec
    from mixgail.trainers.offline_methods import OFFLINE_METHODS

    return OFFLINE_METHODS[algo].roles if algo in OFFLINE_METHODS else method_spec(algo).roles

WHEN_WINDOW = 25
"""The "when" preset's crash window in env steps: the last 25 steps of each failure (0.2 s of a
Hopper-v5 fall at its 8 ms step; on Racing-v0 the approach to the wall, its last 1.25 s at 20 Hz)."""


def reads(algo: str, key: str) -> bool:
    """Whether online method ``algo``'s runs read setting ``key`` (its registry's declaration,
    ``UNUSED_FIELDS``); a run is given only the settings its method reads."""
    return key not in UNUSED_FIELDS.get(algo, ())


def read_by(algo: str, settings: dict[str, Any]) -> dict[str, Any]:
    """The part of ``settings`` that ``algo`` reads (:func:`reads`)."""
    return {k: v for k, v in settings.items() if reads(algo, k)}


def gail_paper_settings() -> dict[str, Any]:
    """The paper's settings that GAIL reads and whose defaults differ from them (empty while
    GAIL's defaults are the paper's: the matrix then needs no separate GAIL (paper) column)."""
    defaults = AdversarialConfig(algo="gail")
    return {k: v for k, v in read_by("gail", PAPER_SETTINGS).items() if getattr(defaults, k) != v}


def _scaled(count: int, scale: float) -> int:
    return max(1, int(round(count * scale)))


def make_preset(name: str, env: str, steps: int | None = None, env_kwargs: dict[str, Any] | None = None,
                pairs: int | None = None) -> Preset:
    """The methods of Table I, II or III for ``env`` (see the module docstring for sizes;
    ``pairs``: the base, GAIL's expert-pair count, instead of the env's).

    - table1: GAIL (2x the expert pairs) vs MixGAIL with conditional eta decay vs MixGAIL with
      constant eta vs gradient-affecting MixGAIL (half expert, half negative).
    - table2: GAIL vs MixGAIL at expert:negative ratios 8:2, 7:3, 5:5, equal total pairs.
    - table3: GAIL vs MixGAIL with exponential eta decay, both with BC pretraining.
    - matrix: the evidence matrix (docs/results/README.md): GAIL vs MixGAIL with the library's
      defaults (every setting the library's default, the eta schedule included) vs MixGAIL with
      the paper's settings (``PAPER_SETTINGS`` and conditional eta decay), Table I's data
      sizes; a "GAIL (paper)" column joins them when GAIL's defaults differ from the paper's.
    - baselines: the benchmark of the field (docs/baselines.md, "The benchmark"): GAIL, MixGAIL,
      2IWIL, IC-GAIL, BC, DWBC and SafeDICE, each at the library's defaults, on Table I's data
      (the pool methods on a pool of MixGAIL's expert and negative episodes,
      mixgail/experiments/runner.py ``pool_key``).
    - verdict: the test stage's five columns (docs/results/protocol.md): GAIL and MixGAIL with
      the library's defaults, each tuned on the same budget (``--tuned``: a tuning.json of
      ``mixgail tune matrix`` on the dev envs, whose "GAIL" and "MixGAIL" choices the tuned
      columns take), and MixGAIL with the paper's settings; Table I's data sizes.
    """
    if name not in PRESETS:
        raise MixgailError(f"unknown preset {name!r}; known presets: {', '.join(PRESETS)}")
    if pairs is not None and not (isinstance(pairs, int) and pairs >= 2):
        raise MixgailError(f"pairs must be an int >= 2, got {pairs!r}")
    profile = env_profile(env)
    base = pairs or profile.base_pairs or PAPER_RC_GAIL_PAIRS
    budget = int(steps) if steps is not None else profile.default_steps or TASK_SIZED
    if steps is not None and budget <= 0:
        raise MixgailError(f"steps must be > 0, got {budget}")
    if name == "table3":
        scale = base / PAPER_RC_GAIL_PAIRS
        # Brief BC pretraining, "to initialise and save time" (Section V-B): 5 epochs put the
        # policy part of the way round the RC circuit (0.2-0.8 progress); 50 epochs already
        # drive it completely in simulation, which would leave nothing to compare.
        bc = {"bc_epochs": 5}
        methods = (
            MethodSpec("GAIL", "gail", _scaled(PAPER_RC_GAIL_PAIRS, scale), 0, bc),
            MethodSpec(
                "MixGAIL", "mixgail", _scaled(PAPER_RC_GAIL_PAIRS / 2, scale), _scaled(PAPER_RC_GAIL_PAIRS / 2, scale),
                {**bc, "eta_schedule": "exponential"},
            ),
        )
        title = "Table III: GAIL vs MixGAIL (exponential eta decay, BC pretraining)"
    elif name == "table1":
        scale = base / PAPER_TORCS_GAIL_PAIRS
        e, n = _scaled(PAPER_MG_EXPERT, scale), _scaled(PAPER_MG_NEGATIVE, scale)
        methods = (
            MethodSpec("GAIL", "gail", _scaled(PAPER_TORCS_GAIL_PAIRS, scale)),
            MethodSpec("MG (decay)", "mixgail", e, n, {"eta_schedule": "conditional"}),
            MethodSpec("MG (const)", "mixgail", e, n, {"eta_schedule": "constant"}),
            MethodSpec("Gradient", "mixgail-gradient", e, n, {"eta_schedule": "exponential"}),
        )
        title = "Table I: GAIL vs MixGAIL (decay / const) vs gradient-affecting MixGAIL"
    elif name == "verdict":
        scale = base / PAPER_TORCS_GAIL_PAIRS
        e, n = _scaled(PAPER_MG_EXPERT, scale), _scaled(PAPER_MG_NEGATIVE, scale)
        gail_pairs = _scaled(PAPER_TORCS_GAIL_PAIRS, scale)
        methods = (
            MethodSpec("GAIL", "gail", gail_pairs, tuned_from=None),
            MethodSpec("GAIL (tuned)", "gail", gail_pairs, tuned_from="GAIL"),
            MethodSpec("MixGAIL", "mixgail", e, n, tuned_from=None),
            MethodSpec("MixGAIL (tuned)", "mixgail", e, n, tuned_from="MixGAIL"),
            MethodSpec("MixGAIL (paper)", "mixgail", e, n, {"eta_schedule": "conditional", **PAPER_SETTINGS},
                       tuned_from=None),
        )
        title = "Verdict: GAIL and MixGAIL (defaults, tuned on equal budgets) vs MixGAIL (the paper's settings)"
    elif name == "when":
        scale = base / PAPER_TORCS_GAIL_PAIRS
        e, n = _scaled(PAPER_MG_EXPERT, scale), _scaled(PAPER_MG_NEGATIVE, scale)
        variants = (Negatives("late"), Negatives("middle"), Negatives("early"), Negatives("late", WHEN_WINDOW))
        methods = (
            MethodSpec("GAIL (tuned)", "gail", _scaled(PAPER_TORCS_GAIL_PAIRS, scale), tuned_from="GAIL"),
            *(MethodSpec(f"MixGAIL (tuned, {v.choice}" + (f", last {v.window} steps" if v.window else "") + ")",
                         "mixgail", e, n, tuned_from="MixGAIL", negatives=v) for v in variants),
        )
        title = ("When: MixGAIL (tuned) against the negatives' quality (late, middle, early failing checkpoints; "
                 f"whole failures or their last {WHEN_WINDOW} steps) vs GAIL (tuned)")
    elif name == "matrix":
        scale = base / PAPER_TORCS_GAIL_PAIRS
        e, n = _scaled(PAPER_MG_EXPERT, scale), _scaled(PAPER_MG_NEGATIVE, scale)
        gail_pairs = _scaled(PAPER_TORCS_GAIL_PAIRS, scale)
        decay = {"eta_schedule": "conditional"}
        paper_gail = gail_paper_settings()
        methods = (
            MethodSpec("GAIL", "gail", gail_pairs),
            *((MethodSpec("GAIL (paper)", "gail", gail_pairs, 0, paper_gail),) if paper_gail else ()),
            MethodSpec("MixGAIL", "mixgail", e, n),  # the library's defaults, whatever they are
            MethodSpec("MixGAIL (paper)", "mixgail", e, n, {**decay, **PAPER_SETTINGS}),
        )
        title = "Evidence matrix: GAIL vs MixGAIL (defaults) vs MixGAIL (the paper's settings)"
    elif name == "baselines":
        methods, title = _baselines(base)
    else:
        scale = base / PAPER_TORCS_GAIL_PAIRS
        total = _scaled(PAPER_MG_EXPERT + PAPER_MG_NEGATIVE, scale)
        methods = [MethodSpec("GAIL", "gail", _scaled(PAPER_TORCS_GAIL_PAIRS, scale))]
        for expert_share, negative_share in ((8, 2), (7, 3), (5, 5)):
            e = int(round(total * expert_share / 10))
            methods.append(
                MethodSpec(f"{expert_share}:{negative_share}", "mixgail", e, total - e, {"eta_schedule": "conditional"})
            )
        methods = tuple(methods)
        title = "Table II: MixGAIL at expert:negative ratios 8:2, 7:3, 5:5 (equal total pairs)"
    return Preset(name=name, title=f"{title} on {env}", env=env, methods=methods, steps=budget,
                  env_kwargs=dict(env_kwargs or {}), tuned_preset="matrix" if name in ("verdict", "when") else "")


def _baselines(base: int) -> tuple[tuple[MethodSpec, ...], str]:
    """The benchmark's columns (docs/baselines.md, "The benchmark"), every one at the library's
    defaults and never tuned, on Table I's data: GAIL and BC on GAIL's expert set (``base``
    pairs), MixGAIL on the half-size expert set and the negatives, and the pool methods on a
    pool of exactly those expert and negative episodes (DWBC with the expert set beside it,
    SafeDICE with the negatives): no column sees an episode MixGAIL does not, GAIL and BC
    excepted, which get as many expert pairs as MixGAIL gets pairs (the paper's convention)."""
    scale = base / PAPER_TORCS_GAIL_PAIRS
    e, n = _scaled(PAPER_MG_EXPERT, scale), _scaled(PAPER_MG_NEGATIVE, scale)
    gail_pairs = _scaled(PAPER_TORCS_GAIL_PAIRS, scale)
    methods = (
        MethodSpec("GAIL", "gail", gail_pairs, tuned_from=None),
        MethodSpec("MixGAIL", "mixgail", e, n, tuned_from=None),
        MethodSpec("2IWIL", "2iwil", e, n, tuned_from=None),
        MethodSpec("IC-GAIL", "ic-gail", e, n, tuned_from=None),
        MethodSpec(offline_label("bc"), "bc", gail_pairs, tuned_from=None),
        MethodSpec(offline_label("dwbc"), "dwbc", e, n, tuned_from=None),
        MethodSpec(offline_label("safedice"), "safedice", e, n, tuned_from=None),
    )
    return methods, "Baselines: GAIL, MixGAIL, 2IWIL, IC-GAIL, BC, DWBC and SafeDICE at their defaults, same data"


def check_tuned_columns(preset: Preset) -> None:
    """Refuse a preset whose tuned columns (``tuned_from`` another label) have no ``--tuned``.

    Raises:
        MixgailError: naming the columns and what to give.
    """
    untuned = [m.label for m in preset.methods if m.tuned_from and not preset.tuned]
    if untuned:
        raise MixgailError(f"{', '.join(untuned)} need --tuned (a tuning.json of mixgail tune {preset.tuned_preset} "
                           "on the dev envs), or --methods without them")


def select_methods(preset: Preset, names: Sequence[str]) -> Preset:
    """``preset`` with only the methods named in ``names`` (labels or slugs, any case), in the
    preset's order; a one-line MixgailError for a name that is not one of its methods.

    Runs of the other methods already in the experiment directory are left as they are, so a
    column can be added to (or rerun in) an experiment without running the rest again.
    """
    wanted = [n.strip() for n in names if n.strip()]
    if not wanted:
        raise MixgailError("--methods names no method")
    known = {m.label.lower(): m for m in preset.methods} | {m.slug: m for m in preset.methods}
    unknown = [n for n in wanted if n.lower() not in known]
    if unknown:
        raise MixgailError(f"--methods {', '.join(unknown)}: not a method of {preset.name}; its methods: "
                           f"{', '.join(m.label for m in preset.methods)}")
    chosen = {known[n.lower()].label for n in wanted}
    return replace(preset, methods=tuple(m for m in preset.methods if m.label in chosen))


STEP_COUNTS = ("steps", "eval_every")
"""Settings counted in steps: env steps in an online column, gradient steps in an offline one."""


def offline_columns(preset: Preset) -> list[MethodSpec]:
    """The columns of ``preset`` that run an offline method."""
    return [m for m in preset.methods if is_offline(m.algo)]


def online_part(preset: Preset) -> Preset:
    """``preset`` with its online columns only (what ``--set`` and ``--grid`` are checked on)."""
    return replace(preset, methods=tuple(m for m in preset.methods if not is_offline(m.algo)))


def check_offline_settings(preset: Preset, keys: Sequence[str]) -> None:
    """Refuse a ``--set`` key that an offline column of ``preset`` does not read (every env-step
    setting: it takes no env step to learn), one counted in steps (:data:`STEP_COUNTS`: env steps
    online, gradient steps offline) or one whose defaults differ among the columns that read it
    (one value for all would erase the comparison), in one line naming the columns.

    Raises:
        MixgailError: the key, the columns and what to do instead.
    """
    from mixgail.trainers.offline_methods import OFFLINE_METHODS

    offline = offline_columns(preset)
    if not offline:
        return
    names = ", ".join(m.label for m in offline)
    for key in keys:
        lacking = [m.label for m in offline if key not in offline_fields(m.algo)]
        if lacking:
            raise MixgailError(f"--set {key}: {', '.join(lacking)} (offline, 0 env steps to learn) do not read it; "
                               "leave them out with --methods, or drop the --set")
        if key in STEP_COUNTS:
            raise MixgailError(f"--set {key}: counted in env steps by the online columns and in gradient steps by "
                               f"{names}; give --steps / --grad-steps, or leave one kind out with --methods")
        values = {repr(getattr(OFFLINE_METHODS[m.algo].config(), key)) for m in offline}
        if key in {f.name for f in fields(AdversarialConfig)}:  # else --set refuses it as unknown
            values |= {repr(getattr(AdversarialConfig(**{**m.overrides, "algo": m.algo}), key))
                       for m in online_part(preset).methods if reads(m.algo, key)}
        if len(values) > 1:
            raise MixgailError(f"--set {key}: the preset's methods differ in it (their defaults), so one value "
                               "for all would erase the comparison")
