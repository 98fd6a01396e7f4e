"""The demo's stated times: README, `mixgail demo --help` and the closing line agree (issue 14)."""

from __future__ import annotations

from pathlib import Path

from mixgail.cli import main
from mixgail.experiments.demo import MEASURED_S

ROOT = Path(__file__).resolve().parents[2]


def test_readme_and_help_state_the_measured_demo_times(capsys) -> None:
    default, quick = MEASURED_S["default"], MEASURED_S["quick"]
    readme = " ".join((ROOT / "README.md").read_text().split())
    assert f"the demo {default} s" in readme
    assert f"`mixgail demo --quick`: {quick} s" in readme
    assert main(["demo", "--help"]) == 0
    help_text = " ".join(capsys.readouterr().out.split())
    assert f"{quick} s instead of {default} s" in help_text
    assert "minutes" not in help_text
