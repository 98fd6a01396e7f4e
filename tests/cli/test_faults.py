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


# -- 1 + 4: --force only replaces what mixgail made ---------------------------------------------
def collect_args(out: Path, *extra: str, pairs: int = 50, seed: int = 0) -> list[str]:
    return ["collect", "--env", RCCAR, "--policy", "scripted", "--pairs", str(pairs), "--label", "expert",
            "--seed", str(seed), "--out", str(out), *extra]  # fmt: skip


def snapshot(path: Path) -> dict[str, bytes]:
    """Every file under ``path`` (or ``path`` itself) with its bytes."""
    if path.is_file():
        return {path.name: path.read_bytes()}
    return {str(p.relative_to(path)): p.read_bytes() for p in sorted(path.rglob("*")) if p.is_file()}


def make_foreign(tmp_path: Path, what: str) -> Path:
    """Something at --out that mixgail did not make (or made as another kind of output)."""
    target = tmp_path / "target"
    if what == "folder":
        target.mkdir()
        (target / "thesis.tex").write_text("years of work")
        (target / "notes").mkdir()
        (target / "notes" / "a.txt").write_text("a")
    elif what == "run":
        target.mkdir()
        (target / "config.json").write_text('{"algo": "gail"}')
        (target / "progress.csv").write_text("env_steps\n0\n")
    else:
        target.write_text("a plain file")
    return target


@pytest.mark.parametrize("what", ["folder", "run", "file"])
def test_collect_force_refuses_what_is_not_a_dataset(what, tmp_path, capsys) -> None:
    target = make_foreign(tmp_path, what)
    before = snapshot(target)
    code, _, err = run(capsys, *collect_args(target, "--force"))
    assert_one_line_error(code, err, str(target))
    assert snapshot(target) == before


def test_collect_force_replaces_a_dataset_and_says_so(tmp_path, capsys) -> None:
    target = tmp_path / "data"
    assert run(capsys, *collect_args(target))[0] == 0
    code, _, err = run(capsys, *collect_args(target, pairs=60, seed=1))
    assert_one_line_error(code, err, "already exists", "--force")
    code, out, err = run(capsys, *collect_args(target, "--force", pairs=60, seed=1))
    assert code == 0, err
    assert "replacing a mixgail dataset" in err and "60 expert pairs" in out


def render_args(out: Path, *extra: str) -> list[str]:
    return ["render", "--env", RCCAR, "--max-steps", "3", "--out", str(out), *extra]


def test_render_refuses_to_overwrite_without_force(tmp_path, capsys) -> None:
    gif = tmp_path / "drive.gif"
    assert run(capsys, *render_args(gif))[0] == 0
    before = gif.read_bytes()
    code, _, err = run(capsys, *render_args(gif, "--seed", "3"))
    assert_one_line_error(code, err, "already exists", "--force")
    assert gif.read_bytes() == before
    code, _, err = run(capsys, *render_args(gif, "--seed", "3", "--force"))
    assert code == 0 and "replacing an animation" in err


@pytest.mark.parametrize("what", ["file", "folder"])
def test_render_force_refuses_what_is_not_an_animation(what, tmp_path, capsys) -> None:
    target = tmp_path / "drive.gif"
    if what == "file":
        target.write_text("not a gif")
    else:
        target.mkdir()
        (target / "keep.txt").write_text("keep")
    before = snapshot(target)
    code, _, err = run(capsys, *render_args(target, "--force"))
    assert_one_line_error(code, err, str(target))
    assert snapshot(target) == before
