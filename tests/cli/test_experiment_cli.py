"""Bad input to `mixgail experiment` / `mixgail demo`: one line, exit 1, nothing written."""

from __future__ import annotations

import pytest

from mixgail.cli import main


@pytest.mark.parametrize(
    "args, message",
    [
        (["table9"], "unknown preset 'table9'; known presets: table1, table2, table3"),
        (["table1", "--env", "NoSuchEnv-v0"], "unknown env 'NoSuchEnv-v0'"),
        (["table1", "--seeds", "0"], "--seeds must be > 0"),
        (["table1", "--seeds", "-2"], "--seeds must be > 0"),
        (["table1", "--backend", "slurm"], "unknown backend 'slurm'"),
        (["table1", "--steps", "-5"], "--steps must be > 0"),
    ],
)
def test_bad_experiment_input(args, message, tmp_path, capsys) -> None:
    out = tmp_path / "exp"
    assert main(["experiment", *args, "--out", str(out)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and message in err[0]
    assert not out.exists()
