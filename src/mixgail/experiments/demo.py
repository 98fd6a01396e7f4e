"""`mixgail demo`: the main job, experiments end to end, sized for 2 cores.

Expert demonstrations -> an under-trained PPO policy's failures as negative
demonstrations -> GAIL and MixGAIL over several seeds in parallel -> a table (hitting times,
IQM, probability of improvement with CIs; printed and in table.md), the learning curves
(curves.png) and, on the built-in driving sims, a GIF of each method's final drive.

``mixgail demo`` runs the demo of ``DEFAULT_ENV``, the evidence matrix's GAIL and MixGAIL
(the library's defaults) on the built-in Racing-v0 at its budget of 1M env steps; ``--env``
runs another env's demo instead: the paper's RC-car Table III on RCCar-v0 (where both methods
reach the expert at once) or GAIL vs MixGAIL on Pendulum-v1. Why Racing-v0, with the
measurements: docs/results/demo/README.md.

Every demo runs on the demo stage's draw (:data:`mixgail.experiments.stage.DEMO`): data seeds,
training seeds and evaluation episodes that no dev selection and no test draw used, so what it
shows was not chosen on the runs it shows. Its data are the same on every host: the expert is
the scripted driver (deterministic numpy) or a shipped PPO expert, and the under-trained PPO
policy whose failures are the negatives is shipped too (``demo_sources/<env>/``, made once by
:func:`make_sources`), since that PPO run trains differently on another host (floating point)
and so would choose another checkpoint. The demo places the shipped sources into its data
directory before the data phase, only where the directory has none yet.
"""

from __future__ import annotations

import json
import re
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

from mixgail.errors import MixgailError
from mixgail.experiments.presets import Preset, make_preset, select_methods
from mixgail.experiments.stage import DEMO, claim_stage

# The report and the runner import scipy and torch, which take seconds: run_demo imports them,
# so that `mixgail demo --help` (which reads DEMOS and MEASURED_S here) stays free of them.


@dataclass(frozen=True)
class DemoSize:
    """How big one mode of a demo is."""

    seeds: int
    steps: int
    """Env steps per run."""
    expert_train_steps: int | None = None
    """The PPO expert's budget on an env without a scripted driver (None: the env profile's)."""
    env: str | None = None
    """The env this size runs on (None: the demo's own). The main job's --quick runs the RC car,
    which GAIL and MixGAIL learn to drive within a few thousand env steps, where Racing-v0 needs
    hundreds of thousands (docs/results/demo/README.md)."""


@dataclass(frozen=True)
class Demo:
    """The demo of one env: a preset (restricted to some of its methods) at two sizes."""

    env: str
    preset: str
    methods: tuple[str, ...] | None
    """Labels of the preset's methods to run (None: all of them)."""
    default: DemoSize
    quick: DemoSize
    shows: str
    """One line: what the demo shows at its default size (printed at the end)."""

    def size(self, quick: bool) -> DemoSize:
        return self.quick if quick else self.default

    def env_of(self, quick: bool) -> str:
        """The env the demo runs at that size."""
        return self.size(quick).env or self.env

    def make_preset(self, quick: bool) -> Preset:
        size = self.size(quick)
        env = self.env_of(quick)
        preset = make_preset(self.preset, env, size.steps)
        if self.methods is not None:
            preset = select_methods(preset, self.methods)
        # The title names what runs (a subset of a preset's columns is not the preset).
        title = (f"{'Quick demo' if quick else 'Demo'}: {' vs '.join(m.label for m in preset.methods)} on {env}, "
                 f"{size.seeds} seeds x {size.steps:,} env steps, {DEMO.name}")
        return replace(preset, expert_train_steps=size.expert_train_steps, title=title)


DEMOS = {
    demo.env: demo
    for demo in (
        Demo(
            env="mixgail/RCCar-v0", preset="table3", methods=None,
            default=DemoSize(seeds=4, steps=100_000), quick=DemoSize(seeds=2, steps=40_960),
            shows="the paper's RC-car Table III: both methods drive the circuit at the first evaluations "
                  "after BC, a tie (docs/results/README.md)",
        ),
        Demo(
            # 1M steps: GAIL's seeds mostly stall at the corner where the negatives crash, while
            # MixGAIL's get past it (docs/results/matrix); 7 seeds x 2 methods fit 15 minutes.
            # In the first 300k steps the two are level (docs/results/demo_300k).
            env="mixgail/Racing-v0", preset="matrix", methods=("GAIL", "MixGAIL"),
            default=DemoSize(seeds=7, steps=1_000_000), quick=DemoSize(seeds=2, steps=20_480, env="mixgail/RCCar-v0"),
            shows="GAIL vs MixGAIL with the library's defaults (centred CoR, constant eta) on the built-in "
                  "TORCS-like Racing-v0, 1M env steps per run (docs/results/demo/README.md)",
        ),
        Demo(
            env="Pendulum-v1", preset="matrix", methods=("GAIL", "MixGAIL"),
            # A 51,200-step PPO expert: the preset's 300k-step expert scored its best there
            # (docs/results/demo/README.md), and the demo saves the other 250k steps.
            default=DemoSize(seeds=10, steps=150_000, expert_train_steps=51_200),
            quick=DemoSize(seeds=2, steps=20_480, expert_train_steps=51_200),
            shows="GAIL vs MixGAIL, both with the library's defaults, on Pendulum-v1, where the "
                  "under-trained policy's failed swing-ups are the negatives (docs/results/demo/README.md)",
        ),
    )
}
DEFAULT_ENV = "mixgail/Racing-v0"
"""The env of ``mixgail demo`` (the main job: a built-in simulator)."""

MEASURED_S = {"default": 2681, "quick": 25}
"""Wall time of ``mixgail demo`` and ``mixgail demo --quick`` on the project's 2-core machine;
the README and ``mixgail demo --help`` state the same figures (tests/experiments/test_demo.py).
The default's is the published demo-stage run's (docs/results/demo), beside an experiment sweep
under ``nice -n 10``; on a quiet machine the same size took 597 s."""

MEASURED_LOAD = "load average 3.2-6.8 beside an experiment sweep, not a quiet machine (597 s when quiet); --quick: load 1.6-2.2, from a fresh clone"
"""The load the ``MEASURED_S`` figures were measured under (stated with them)."""


def demo_for(env: str) -> Demo:
    """The demo of ``env``; a one-line MixgailError for an env that has none."""
    if env not in DEMOS:
        raise MixgailError(f"no demo for {env!r}; demos: {', '.join(DEMOS)}")
    return DEMOS[env]


def demo_out(out: str | Path, env: str, quick: bool) -> Path:
    """Where a demo writes: ``out`` for the default env's, ``out/<env>`` for another env's, and
    ``quick/`` under either for --quick, so that sizes and envs never meet in one experiment."""
    out = Path(out)
    if env != DEFAULT_ENV:
        out = out / env.replace("/", "-")
    return out / "quick" if quick else out


SOURCES_DIR = Path(__file__).with_name("demo_sources")
"""The shipped data sources, one folder per env (:func:`sources_of`)."""
SOURCES_RECORD = "sources.json"
"""In a shipped sources folder: how its policies were made (command, commit, host, seeds)."""
NEGATIVE_RECORD = "negative_source.json"
EXPERT_FILES = ("policy.pt", "policy_best.pt")
"""A PPO expert as the data phase reuses it (``data/expert_ppo/``, mixgail/experiments/datasets.py)."""


def sources_of(env: str) -> Path:
    """The folder of ``env``'s shipped sources (``demo_sources/mixgail-Racing-v0``)."""
    return SOURCES_DIR / env.replace("/", "-")


def _copy_new(src: Path, dest: Path) -> None:
    """Copy ``src`` to ``dest``, which must not exist (the demo never overwrites data)."""
    dest.parent.mkdir(parents=True, exist_ok=True)
    with src.open("rb") as fin, dest.open("xb") as fout:
        shutil.copyfileobj(fin, fout)


def place_sources(env: str, data_dir: Path, env_kwargs: dict | None = None,
                  log: Callable[[str], None] = print) -> list[Path]:
    """Put ``env``'s shipped sources into ``data_dir`` where it holds none of that kind yet:
    the negatives' checkpoint (``undertrained_ppo/checkpoints/`` and ``negative_source.json``,
    which the data phase then reuses) where there is no negative source, negative dataset or
    under-trained run; a PPO expert (``expert_ppo/``) where there is no expert run or dataset.
    Nothing is overwritten. Returns the files placed (none: ``env`` ships none, or the data
    directory already has its own)."""
    shipped = sources_of(env)
    record_path = shipped / SOURCES_RECORD
    if not record_path.is_file():
        return []
    made = json.loads(record_path.read_text())
    if dict(env_kwargs or {}) != made.get("env_kwargs", {}):
        log(f"the shipped sources of {env} were made with env_kwargs {made.get('env_kwargs', {})}, not "
            f"{env_kwargs}; the data phase makes its own")
        return []
    data_dir = Path(data_dir)
    placed: list[Path] = []
    negative = shipped / NEGATIVE_RECORD
    has_negative = ((data_dir / NEGATIVE_RECORD).exists() or (data_dir / "undertrained_ppo").exists()
                    or any(data_dir.glob("negative_*")))
    if negative.is_file() and not has_negative:
        record = json.loads(negative.read_text())
        name = Path(record["checkpoint"]).name
        dest = data_dir / "undertrained_ppo" / "checkpoints" / name
        _copy_new(shipped / name, dest)
        # The record as the data phase writes it (the checkpoint where it now is), saying where it came from.
        record = {**record, "checkpoint": str(dest), "shipped": f"mixgail/experiments/demo_sources/{shipped.name}/{name}"}
        with (data_dir / NEGATIVE_RECORD).open("x") as f:
            f.write(json.dumps(record, indent=2) + "\n")
        placed += [dest, data_dir / NEGATIVE_RECORD]
    expert = shipped / "expert_ppo"
    has_expert = (data_dir / "expert_ppo").exists() or any(re.fullmatch(r"expert_\d+", p.name)
                                                           for p in data_dir.glob("expert_*"))
    if all((expert / f).is_file() for f in EXPERT_FILES) and not has_expert:
        for f in EXPERT_FILES:
            _copy_new(expert / f, data_dir / "expert_ppo" / f)
            placed.append(data_dir / "expert_ppo" / f)
    if placed:
        log(f"placed the shipped data sources of {env} (mixgail/experiments/demo_sources/{shipped.name}) in {data_dir}: "
            + ", ".join(str(p.relative_to(data_dir)) for p in placed))
    return placed


def make_sources(env: str, work: str | Path, quick: bool = False, dest: Path | None = None) -> Path:
    """Make ``env``'s demo sources once: run the demo's data phase (its preset, :data:`DEMO`'s
    seeds) into ``work`` without shipped sources, then copy the negatives' chosen checkpoint and
    its record (and a PPO expert's two policies) into ``dest`` (default :func:`sources_of`) with a
    :data:`SOURCES_RECORD`. ``env`` is the env the data are made on (the demo's or, ``quick``,
    its quick size's). Refuses a ``dest`` that exists."""
    import platform
    import subprocess

    from mixgail.experiments.runner import prepare_data

    demo = next((d for d in DEMOS.values() if d.env_of(quick) == env), None)
    if demo is None:
        raise MixgailError(f"no demo runs on {env} at {'--quick' if quick else 'its default size'}")
    dest = Path(dest) if dest is not None else sources_of(env)
    if dest.exists():
        raise MixgailError(f"{dest} exists; remove it to make the sources again")
    work = Path(work)
    preset = demo.make_preset(quick)
    claim_stage(work, DEMO)
    started = time.perf_counter()
    prepare_data(preset, work, draw=DEMO)
    data = work / "data"
    dest.mkdir(parents=True)
    record = json.loads((data / NEGATIVE_RECORD).read_text())
    chosen = Path(record["checkpoint"])
    shutil.copyfile(chosen, dest / chosen.name)

    def relative(path: str) -> str:
        parts = Path(path).parts
        return str(Path(*parts[parts.index("undertrained_ppo"):]))

    record["checkpoint"] = relative(record["checkpoint"])
    for c in record.get("candidates", []):
        c["checkpoint"] = relative(c["checkpoint"])
    (dest / NEGATIVE_RECORD).write_text(json.dumps(record, indent=2) + "\n")
    files = [chosen.name, NEGATIVE_RECORD]
    if (data / "expert_ppo" / "policy_best.pt").exists():
        (dest / "expert_ppo").mkdir()
        for f in EXPERT_FILES:
            shutil.copyfile(data / "expert_ppo" / f, dest / "expert_ppo" / f)
            files.append(f"expert_ppo/{f}")
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                                cwd=Path(__file__).parent).stdout.strip() or None
    except OSError:
        commit = None
    made = {
        "env": env, "env_kwargs": dict(preset.env_kwargs), "draw": DEMO.to_dict(),
        "command": f"python3 -c \"from mixgail.experiments.demo import make_sources; "
                   f"make_sources({env!r}, {str(work)!r}{', quick=True' if quick else ''})\"",
        "commit": commit, "host": f"{platform.node()} ({platform.machine()}, {platform.system()})",
        "seconds": round(time.perf_counter() - started),
        "files": files,
        "note": ("made once on one host; another host trains the under-trained PPO (and a PPO expert) to other "
                 "floats, so it would choose another checkpoint: the demo ships these instead"),
    }
    (dest / SOURCES_RECORD).write_text(json.dumps(made, indent=2) + "\n")
    return dest


def run_demo(out: str | Path, quick: bool = False, workers: int | None = None, show_progress: bool = True,
             env: str = DEFAULT_ENV) -> Path:
    """Run the demo of ``env`` into :func:`demo_out` of ``out``; returns the path of its table.md
    (``show_progress``: bars on stderr)."""
    from mixgail.drive import record_policy_gif
    from mixgail.envs.profiles import env_profile
    from mixgail.experiments.report import render_markdown
    from mixgail.experiments.runner import run_experiment
    from mixgail.nets.policy import Policy

    started = time.perf_counter()
    demo = demo_for(env)
    out = demo_out(out, env, quick)
    size = demo.size(quick)
    preset = demo.make_preset(quick)
    env = demo.env_of(quick)
    # The demo's own stage (stage.json, data/draw.json), then its shipped sources, then the data phase.
    claim_stage(out, DEMO)
    place_sources(env, out / "data", preset.env_kwargs)
    report, _ = run_experiment(preset, size.seeds, out, workers=workers, show_progress=show_progress, draw=DEMO)
    print()
    print(render_markdown(report))
    if env_profile(env).scripted_driver is not None:  # the built-in sims draw their drives
        for method in preset.methods:
            policy_path = out / method.slug / "seed_0" / "policy.pt"
            if policy_path.exists():
                gif = out / f"drive_{method.slug}.gif"
                record_policy_gif(env, Policy.load(policy_path, env_id=env), gif, seed=0)
                print(f"wrote {gif} (final drive of {method.label}, seed 0)")
    print(f"wrote {out / 'table.md'}, {out / 'table.csv'}, {out / 'curves.png'}")
    if quick:
        print(f"--quick shows the pipeline at a size that learns ({size.seeds} seeds x {size.steps:,} env steps on "
              f"{env}), not the comparison; without --quick: {demo.shows}")
    else:
        print(f"what this compares: {demo.shows}")
    mode = "quick" if quick else "default"
    print(f"demo finished in {time.perf_counter() - started:.0f} s"
          + (f" ({MEASURED_S[mode]} s measured on the project's 2-core machine, {MEASURED_LOAD})" if env == DEFAULT_ENV else ""))
    return out / "table.md"
