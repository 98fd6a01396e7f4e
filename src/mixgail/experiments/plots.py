"""Learning-curve figures like the paper's Figures 3 and 6 (matplotlib, no display needed)."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from mixgail.experiments.metrics import THRESHOLD, average_curves


def plot_curves(
    curves: Mapping[str, Sequence[tuple[np.ndarray, np.ndarray]]],
    path: str | os.PathLike,
    threshold: float = THRESHOLD,
    title: str | None = None,
) -> None:
    """Scaled performance against env steps: the seed mean (bold), mean +- std (shaded), and
    the ``threshold`` of the expert's performance as a dotted line. Written atomically."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.0, 4.2), dpi=120)
    for label, runs in curves.items():
        steps, mean, std = average_curves(list(runs))
        (line,) = ax.plot(steps, mean, lw=2.2, label=f"{label} ({len(runs)} seeds)")
        ax.fill_between(steps, mean - std, mean + std, color=line.get_color(), alpha=0.18, lw=0)
    ax.axhline(threshold, color="black", ls=":", lw=1.2, label=f"{threshold:.0%} of expert")
    ax.set_xlabel("environment steps")
    ax.set_ylabel("scaled performance")
    if title:
        import textwrap

        ax.set_title("\n".join(textwrap.wrap(title, 70)), fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".png")
    os.close(fd)
    try:
        fig.savefig(tmp)
        os.replace(tmp, path)
    finally:
        plt.close(fig)
        if os.path.exists(tmp):
            os.unlink(tmp)
