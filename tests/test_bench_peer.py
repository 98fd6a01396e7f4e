"""bench/peer_imitation.py's bad input: a peer venv that is missing, lacks imitation or holds
another version than asked ends the bench with one line on stderr and exit status 2, before
any data is made or anything is trained (fake peer pythons stand in for the venv)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "bench" / "peer_imitation.py"
ENV = {k: v for k, v in os.environ.items() if k != "MIXGAIL_PEER_PYTHON"}


def _fake_python(tmp_path: Path, versions: dict[str, str]) -> Path:
    """An executable that answers ``imitation_side.py --version`` with ``versions``."""
    path = tmp_path / "python"
    path.write_text(f"#!/bin/sh\necho '{json.dumps(versions)}'\n")
    path.chmod(0o755)
    return path


def _bench(tmp_path: Path, *args: str) -> subprocess.CompletedProcess:
    out = tmp_path / "result.json"
    proc = subprocess.run([sys.executable, str(BENCH), "--out", str(out), "--work", str(tmp_path / "work"), *args],
                          capture_output=True, text=True, timeout=120, env=ENV)
    assert not out.exists() and not (tmp_path / "work" / "expert").exists()
    return proc


@pytest.mark.parametrize("versions, message", [
    ({"imitation": "0.4.0"}, "has imitation 0.4.0, but --peer-version asks for 1.0.1"),
    ({"imitation": "not installed"}, "imitation 1.0.1 is not installed in"),
])
def test_a_peer_without_the_asked_version_is_a_one_line_error(tmp_path: Path, versions, message) -> None:
    proc = _bench(tmp_path, "--peer-python", str(_fake_python(tmp_path, versions)))
    assert proc.returncode == 2
    assert message in proc.stderr and proc.stderr.count("\n") == 1, proc.stderr


def test_a_missing_peer_python_is_a_one_line_error(tmp_path: Path) -> None:
    proc = _bench(tmp_path, "--peer-python", str(tmp_path / "no_venv" / "bin" / "python"))
    assert proc.returncode == 2
    assert "no such executable" in proc.stderr and proc.stderr.count("\n") == 1, proc.stderr
    proc = _bench(tmp_path)  # neither --peer-python nor MIXGAIL_PEER_PYTHON
    assert proc.returncode == 2 and "--peer-python is required" in proc.stderr, proc.stderr
