"""Figures of a report (matplotlib, no display needed): learning curves like the paper's
Figures 3 and 6, and performance profiles (Agarwal et al. 2021)."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from mixgail.experiments.metrics import THRESHOLD, average_curves
from mixgail.experiments.statistics import mean_band, performance_profile
from mixgail.outputs import temp_sibling

BAND = "shaded: 95% bootstrap CI of the mean over seeds"


def plot_curves(
    curves: Mapping[str, Sequence[tuple[np.ndarray, np.ndarray]]],
    path: str | os.PathLike,
    threshold: float = THRESHOLD,
    title: str | None = None,
) -> None:
    """Scaled performance against env steps: the seed mean (bold), the 95% bootstrap CI of
    the mean (shaded; stated in the legend), and the ``threshold`` of the expert's performance
    as a dotted line. The legend sits outside the axes, so it never covers data."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9.0, 4.2), dpi=120)
    for label, runs in curves.items():
        steps, mean, _ = average_curves(list(runs))
        grid_values = np.stack([np.interp(steps, s, v) for s, v in runs])
        low, high = mean_band(grid_values)
        (line,) = ax.plot(steps, mean, lw=2.2, label=f"{label} ({len(runs)} seeds)")
        ax.fill_between(steps, low, high, color=line.get_color(), alpha=0.18, lw=0)
    ax.axhline(threshold, color="black", ls=":", lw=1.2, label=f"{threshold:.0%} of expert")
    ax.plot([], [], " ", label=BAND.replace(": ", ":\n"))
    ax.set_xlabel("environment steps")
    ax.set_ylabel("scaled performance")
    _finish(fig, ax, title, path)


def plot_profiles(
    final_scores: Mapping[str, Sequence[float]], path: str | os.PathLike, title: str | None = None
) -> None:
    """Performance profiles: the fraction of seeds whose final scaled performance exceeds tau,
    per method, with the 95% stratified-bootstrap band (Agarwal et al. 2021, Fig. 5)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    highest = max(max(v) for v in final_scores.values())
    taus = np.linspace(0.0, max(1.2, float(highest) + 0.05), 121)
    fig, ax = plt.subplots(figsize=(9.0, 4.2), dpi=120)
    for label, scores in final_scores.items():
        fraction, low, high = performance_profile(np.asarray(scores, np.float64), taus)
        (line,) = ax.plot(taus, fraction, lw=2.0, label=f"{label} ({len(scores)} seeds)")
        ax.fill_between(taus, low, high, color=line.get_color(), alpha=0.15, lw=0, step=None)
    ax.axvline(THRESHOLD, color="black", ls=":", lw=1.2, label=f"{THRESHOLD:.0%} of expert")
    ax.plot([], [], " ", label="shaded: 95% stratified\nbootstrap CI")
    ax.set_xlabel("final scaled performance tau")
    ax.set_ylabel("fraction of seeds with score > tau")
    ax.set_ylim(-0.02, 1.02)
    _finish(fig, ax, f"Performance profile: {title}" if title else "Performance profile", path)


def _finish(fig, ax, title: str | None, path: str | os.PathLike) -> None:
    """Title, grid, a legend outside the axes, then an atomic write of the PNG."""
    import matplotlib.pyplot as plt

    if title:
        import textwrap

        ax.set_title("\n".join(textwrap.wrap(title, 80)), fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    fig.tight_layout()
    path = Path(path)
    # Not tempfile.mkstemp (issue 31): its files are mode 0600 where every other output is
    # 0644 (the umask's), and its tmpXXXX.png names are not ones the leftover cleanup knows;
    # a temp_sibling is created like any file and removed by the next run if a kill leaves it.
    tmp = temp_sibling(path)
    try:
        _save_png(fig, tmp)
        os.replace(tmp, path)
    finally:
        plt.close(fig)
        tmp.unlink(missing_ok=True)


def _save_png(fig, path: Path) -> None:
    """``fig`` as a 256-colour palette PNG: a line plot on white needs no more, and the file is
    about 0.4x matplotlib's RGBA one (docs/results stays within its size limit). No dithering,
    so the quantisation is deterministic; the ``Software`` chunk names matplotlib's and Pillow's
    versions, the two that decide the bytes (tests/experiments/test_published_reports.py)."""
    import matplotlib
    import PIL
    from PIL import Image, PngImagePlugin

    fig.savefig(path, format="png")  # then rewritten in place: ``path`` is the caller's temporary
    with Image.open(path) as rgba:
        palette = rgba.convert("RGB").quantize(colors=256, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    info = PngImagePlugin.PngInfo()
    info.add_text("Software", f"Matplotlib version{matplotlib.__version__}, https://matplotlib.org/; "
                              f"Pillow {PIL.__version__} (256-colour palette)")
    palette.save(path, format="PNG", optimize=True, pnginfo=info)
