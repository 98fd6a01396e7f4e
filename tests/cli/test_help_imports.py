"""Building the CLI and its help imports neither torch nor scipy nor numba.

Those take seconds to import (about 4 s for ``mixgail --help`` when they did, 0.6 s
without); a command imports them when it runs. Every command's options are generated from
config dataclasses (:mod:`mixgail.cli.options`), so the configs, and the modules they read
(method and optimiser registries, reward names, the demo's sizes), stay free of them too.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

SRC = str(Path(__file__).resolve().parents[2] / "src")
HEAVY = ("torch", "scipy", "numba")

# Run in a fresh interpreter: this test process has imported torch long ago.
SCRIPT = """
import contextlib, io, json, sys

import typer

from mixgail.cli import _load_commands, main
from mixgail.cli.app import app

_load_commands()


def paths(command, path):
    yield path
    for name, sub in sorted(getattr(command, "commands", {}).items()):
        yield from paths(sub, path + [name])


helps = {}
for path in paths(typer.main.get_command(app), []):
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = main([*path, "--help"])
    helps[" ".join(path)] = (code, out.getvalue())
print(json.dumps({"helps": helps, "heavy": [m for m in %r if m in sys.modules]}))
""" % (HEAVY,)


def test_the_help_of_every_command_imports_neither_torch_nor_scipy_nor_numba() -> None:
    proc = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, timeout=120,
                          env={**os.environ, "PYTHONPATH": SRC, "COLUMNS": "120"})  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    helps = result["helps"]
    # The walk saw every command group and command, and each printed its help.
    assert {"", "train", "expert", "demo", "experiment", "datasets", "datasets info", "torcs install"} <= set(helps)
    for path, (code, text) in helps.items():
        assert code == 0 and "Usage:" in text, (path, code, text)
    assert "--ppo-clip-range" in helps["expert"][1] and "--cor-method" in helps["train"][1]
    assert result["heavy"] == [], f"building the CLI's help imported {', '.join(result['heavy'])}"
