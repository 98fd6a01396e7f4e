"""The fault battery of issue 15 through mixgail.cli.main: usage errors, --force on things
mixgail did not make, existing outputs, environment faults (full disk, read-only file
system, --out under a file), hand-edited metadata, TORCS --force, malicious checkpoints,
concurrent writers, leftovers of kill -9. Each case: one `error: ...` line, exit 1, and
nothing that was there before is lost."""

from __future__ import annotations

from pathlib import Path

import pytest

from mixgail.cli import main

RCCAR = "mixgail/RCCar-v0"


def run(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    code = main([str(a) for a in args])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def assert_one_line_error(code: int, err: str, *fragments: str) -> None:
    assert code == 1, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    for fragment in fragments:
        assert fragment in lines[0], err


# -- 11: usage errors ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    "args, fragments",
    [
        (["train", "--algo", "gail", "--env", RCCAR, "--expert", "e", "--steps", "abc", "--out", "o"],
         ("'--steps'", "integer", "mixgail train --help")),
        (["collect", "--env", RCCAR, "--policy", "scripted", "--pairs", "1.5", "--label", "expert",
          "--seed", "0", "--out", "o"], ("'--pairs'",)),
        (["train", "--algo", "gail", "--env", RCCAR, "--expert", "e", "--steps", "10"], ("Missing option", "'--out'")),
        (["expert", "--env", RCCAR, "--steps", "10", "--out", "o", "--no-such-option"], ("No such option", "--no-such-option")),
        (["train", "--algo"], ("'--algo' requires an argument",)),
        (["render", "--out", "x.gif", "--seed", "one"], ("'--seed'",)),
        (["no-such-command"], ("No such command",)),
        (["datasets", "info"], ("Missing argument",)),
    ],
)
def test_usage_errors_are_one_line(args, fragments, tmp_path, capsys, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    code, out, err = run(capsys, *args)
    assert_one_line_error(code, err, *fragments)
    assert "Usage:" not in out + err and "╭" not in out + err
    assert list(tmp_path.iterdir()) == []


def test_help_still_shows_usage(capsys) -> None:
    code, out, _ = run(capsys, "train", "--help")
    assert code == 0 and "Usage" in out and "--steps" in out
