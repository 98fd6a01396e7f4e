"""Every committed report under docs/results regenerates byte for byte from its runs.

A report folder is any folder under docs/results that holds ``table.md`` and ``report.json``
(found by glob, so a new folder is covered the day it is committed). The whole of docs/results
is copied to a temporary directory once per test process, so that whatever the report writer
reads (the runs in the folder, or runs another folder stores and this one refers to) is where it
was committed; ``mixgail.experiments.report.write_report`` then rewrites each copied folder, and its
``table.md``, ``table.csv`` and ``report.json`` must equal the committed files byte for byte.

The figures are byte-identical too when they are drawn by the matplotlib and quantised by the
Pillow that made the committed ones (checked on the project's machine: every committed
``curves.png`` and ``profile.png`` comes out identical, run after run). PNG bytes depend on
matplotlib's rasteriser and Pillow's palette quantisation (mixgail/experiments/plots.py), the
PNG's ``Software`` chunk names both versions, and pyproject.toml pins neither, so the figure
test compares figure bytes only under the versions the committed PNG names, and under any
other warns that it did not; the text files are compared everywhere. The whole module takes 21-33 s
of CPU (write_report over the 22 folders of today; 29-68 s wall at load average 3.4-6.5 on the
project's 2-core machine), so it is not marked slow.
"""

from __future__ import annotations

import difflib
import shutil
import warnings
from pathlib import Path

import pytest

from mixgail.experiments.report import write_report

RESULTS = Path(__file__).resolve().parents[2] / "docs" / "results"
REPORTS = sorted(p.parent.relative_to(RESULTS) for p in RESULTS.glob("**/table.md") if (p.parent / "report.json").is_file())
TEXT_FILES = ("table.md", "table.csv", "report.json")
FIGURES = ("curves.png", "profile.png")


@pytest.fixture(scope="module")
def copied(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A copy of docs/results (one per test process: each test rewrites its own folder in it)."""
    copy = tmp_path_factory.mktemp("published") / "results"
    shutil.copytree(RESULTS, copy, symlinks=True)
    return copy


def test_the_published_reports_are_found() -> None:
    # Every table.md under docs/results belongs to a report folder the test regenerates; one
    # without report.json would otherwise be skipped silently.
    tables = sorted(p.parent.relative_to(RESULTS) for p in RESULTS.glob("**/table.md"))
    assert tables == REPORTS and len(REPORTS) > 0


def _drawn_by(png: Path) -> str:
    """The 'Software' text chunk matplotlib writes into a PNG (its version)."""
    from PIL import Image

    with Image.open(png) as image:
        return str(image.info.get("Software", ""))


@pytest.mark.parametrize("folder", REPORTS, ids=str)
def test_report_regenerates_byte_identical(folder: Path, copied: Path) -> None:
    import matplotlib

    write_report(copied / folder)
    for name in TEXT_FILES:
        committed = (RESULTS / folder / name).read_bytes()
        remade = (copied / folder / name).read_bytes()
        if remade != committed:
            diff = difflib.unified_diff(committed.decode().splitlines(), remade.decode().splitlines(),
                                        f"docs/results/{folder}/{name}", "regenerated", lineterm="", n=1)
            pytest.fail(f"docs/results/{folder}/{name} differs from what `mixgail report` writes now:\n"
                        + "\n".join(list(diff)[:40]))
    import PIL

    for name in FIGURES:
        committed = RESULTS / folder / name
        drawn_by = _drawn_by(committed)
        if f"version{matplotlib.__version__}," not in drawn_by or f"Pillow {PIL.__version__} " not in drawn_by:
            warnings.warn(f"docs/results/{folder}/{name} not compared: drawn by {drawn_by!r}, this is "
                          f"matplotlib {matplotlib.__version__} with Pillow {PIL.__version__} (PNG bytes compare "
                          "under the same versions only)")
            continue
        assert (copied / folder / name).read_bytes() == committed.read_bytes(), (
            f"docs/results/{folder}/{name} differs from the figure `mixgail report` draws now")
