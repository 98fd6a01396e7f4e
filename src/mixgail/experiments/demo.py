"""`mixgail demo`: the paper's RC car experiment (Table III, Figures 4-6) on RCCar-v0.

scripted expert -> 4,510 / 2,255 expert pairs; an under-trained PPO policy's crashing drives
-> 2,255 negative pairs; GAIL and MixGAIL (exponential eta decay), both pretrained with BC,
several seeds in parallel -> a Table III-style comparison (printed and in table.md), the
learning curves (curves.png, like Figure 6) and a GIF of each method's final drive (like
Figures 4-5).
"""

from __future__ import annotations

import time
from pathlib import Path

from mixgail.experiments.presets import make_preset
from mixgail.experiments.report import render_markdown
from mixgail.experiments.runner import run_experiment

ENV = "mixgail/RCCar-v0"

SETTINGS = {
    # seeds, env steps per run
    "default": {"seeds": 4, "steps": 100_000},
    "quick": {"seeds": 2, "steps": 40_960},
}
"""Sized to finish in a few minutes on 2 cores (see MEASURED_S)."""

MEASURED_S = {"default": 89, "quick": 33}
"""Wall time of ``mixgail demo`` (and ``--quick``) measured on the project's 2-core machine; the
README and ``mixgail demo --help`` state the same figures (tests/experiments/test_demo.py)."""


def run_demo(out: str | Path, quick: bool = False, workers: int | None = None, show_progress: bool = True) -> Path:
    """Run the demo into ``out``; returns the path of table.md (``show_progress``: bars on stderr)."""
    from mixgail.drive import record_policy_gif
    from mixgail.nets.policy import Policy

    started = time.perf_counter()
    out = Path(out)
    settings = SETTINGS["quick" if quick else "default"]
    preset = make_preset("table3", ENV, settings["steps"])
    report, _ = run_experiment(preset, settings["seeds"], out, workers=workers, show_progress=show_progress)
    print()
    print(render_markdown(report))
    for method in preset.methods:
        policy_path = out / method.slug / "seed_0" / "policy.pt"
        if policy_path.exists():
            gif = out / f"drive_{method.slug}.gif"
            record_policy_gif(ENV, Policy.load(policy_path, env_id=ENV), gif, seed=0)
            print(f"wrote {gif} (final drive of {method.label}, seed 0)")
    print(f"wrote {out / 'table.md'}, {out / 'table.csv'}, {out / 'curves.png'}")
    name = "quick" if quick else "default"
    print(f"demo finished in {time.perf_counter() - started:.0f} s "
          f"({MEASURED_S[name]} s measured on the project's 2-core machine)")
    return out / "table.md"
