"""`mixgail train --rollout-workers N [--backend local|ray] [--address HOST:PORT]`: a run with
workers through the CLI, and each bad input a one-line error before anything is written."""

from __future__ import annotations

import json
import signal
import socket
import sys
import threading
from pathlib import Path

import pytest

from mixgail.cli import main
from mixgail.data.collect import collect
from mixgail.data.demonstrations import save_demonstrations

ENV = "mixgail/RCCar-v0"


@pytest.fixture(scope="module")
def data(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("data")
    expert = collect(ENV, "scripted", 300, "expert", seed=0, num_envs=2)
    negative = collect(ENV, "scripted", 300, "negative", seed=1, noise=1.0, crashed_only=True, num_envs=2)
    return save_demonstrations(expert, root / "expert"), save_demonstrations(negative, root / "negative")


def _args(data: tuple[Path, Path], out: Path, *extra: str) -> list[str]:
    expert, negative = data
    return ["train", "--algo", "mixgail", "--env", ENV, "--expert", str(expert), "--negative", str(negative),
            "--steps", "256", "--num-envs", "4", "--rollout-steps", "32", "--eval-episodes", "1", "-q",
            "--out", str(out), *extra]  # fmt: skip


def _one_line_error(capsys: pytest.CaptureFixture[str], args: list[str], *fragments: str) -> None:
    code = main(args)
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert code == 1 and len(lines) == 1 and lines[0].startswith("error: "), err
    for fragment in fragments:
        assert fragment in lines[0], err


def test_a_run_with_two_local_workers_records_them(tmp_path, capsys, data) -> None:
    out = tmp_path / "run"
    assert main(_args(data, out, "--rollout-workers", "2")) == 0, capsys.readouterr().err
    config = json.loads((out / "config.json").read_text())
    assert config["rollout_workers"] == 2 and config["rollout_backend"] == "local"
    assert "time/workers_s" in (out / "progress.csv").read_text().splitlines()[0]


@pytest.mark.parametrize(
    "extra, message",
    [
        (("--rollout-workers", "0"), "--rollout-workers must be >= 1, got 0"),
        (("--rollout-workers", "-2"), "--rollout-workers must be >= 1, got -2"),
        (("--rollout-workers", "5"), "--rollout-workers 5 exceeds --num-envs 4: each worker steps at least one sub-env"),
        (("--backend", "ray"), "--backend places rollout workers; give --rollout-workers N with it"),
        (("--rollout-workers", "2", "--backend", "mpi"), "unknown --backend 'mpi'; known: local, ray"),
        (("--rollout-workers", "2", "--address", "127.0.0.1:6379"), "--address is the Ray cluster of --backend ray"),
    ],
)
def test_bad_worker_options(tmp_path, capsys, data, extra, message) -> None:
    _one_line_error(capsys, _args(data, tmp_path / "run", *extra), message)
    assert not (tmp_path / "run").exists()


def test_bc_takes_no_workers(tmp_path, capsys, data) -> None:
    args = ["train", "--algo", "bc", "--env", ENV, "--expert", str(data[0]), "--steps", "10", "--out",
            str(tmp_path / "run"), "--rollout-workers", "2", "--backend", "ray"]  # fmt: skip
    _one_line_error(capsys, args, "--rollout-workers, --backend do(es) not apply to --algo bc")


def test_the_ray_backend_without_ray_says_how_to_install_it(tmp_path, capsys, data, monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError
    _one_line_error(capsys, _args(data, tmp_path / "run", "--rollout-workers", "2", "--backend", "ray"),
                    "the ray backend needs Ray: python3 -m pip install -c constraints.txt 'ray[default]'")
    assert not (tmp_path / "run").exists()


class _Bound:
    """A guard for tests of bounded waits: a hang fails the test instead of stalling the suite."""

    def __init__(self, seconds: float) -> None:
        self.seconds = seconds

    def __enter__(self) -> None:
        def expired(signum, frame):
            raise AssertionError(f"still waiting after {self.seconds:g} s: not bounded")

        self._previous = signal.signal(signal.SIGALRM, expired)
        signal.setitimer(signal.ITIMER_REAL, self.seconds)

    def __exit__(self, *exc: object) -> None:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, self._previous)


def test_an_address_nobody_listens_on_is_one_line(tmp_path, capsys, data) -> None:
    pytest.importorskip("ray")
    with socket.socket() as s:  # a free port, closed again: connecting is refused
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with _Bound(60):
        _one_line_error(capsys, _args(data, tmp_path / "run", "--rollout-workers", "2", "--backend", "ray",
                                      "--address", f"127.0.0.1:{port}"),
                        f"cannot reach the Ray cluster at 127.0.0.1:{port}", "ray start --head")  # fmt: skip
    assert not (tmp_path / "run").exists()


def test_an_address_that_never_answers_is_one_line_within_the_bound(tmp_path, capsys, data, monkeypatch) -> None:
    """A port that accepts and stays silent (Ray itself waits minutes there): the probe's
    timeout ends it."""
    pytest.importorskip("ray")
    import mixgail.ray_cluster

    monkeypatch.setattr(mixgail.ray_cluster, "CONNECT_TIMEOUT_S", 1.0)
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(4)
    accepted: list[socket.socket] = []
    threading.Thread(target=lambda: accepted.append(server.accept()[0]), daemon=True).start()
    address = f"127.0.0.1:{server.getsockname()[1]}"
    try:
        with _Bound(60):
            _one_line_error(capsys, _args(data, tmp_path / "run", "--rollout-workers", "2", "--backend", "ray",
                                          "--address", address),
                            f"cannot reach the Ray cluster at {address} (timed out within 1 s)")  # fmt: skip
    finally:
        server.close()
        for conn in accepted:
            conn.close()


def test_an_address_where_something_else_answers_is_one_line(tmp_path, capsys, data) -> None:
    pytest.importorskip("ray")
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(4)

    def answer() -> None:
        conn, _ = server.accept()
        conn.recv(64)
        conn.sendall(b"HTTP/1.1 400 Bad Request\r\n\r\n")  # e.g. the dashboard's port
        conn.close()

    threading.Thread(target=answer, daemon=True).start()
    address = f"127.0.0.1:{server.getsockname()[1]}"
    try:
        with _Bound(60):
            _one_line_error(capsys, _args(data, tmp_path / "run", "--rollout-workers", "2", "--backend", "ray",
                                          "--address", address),
                            f"{address} does not answer as a Ray head")  # fmt: skip
    finally:
        server.close()


def test_an_address_that_is_not_host_port_is_one_line(tmp_path, capsys, data) -> None:
    pytest.importorskip("ray")
    _one_line_error(capsys, _args(data, tmp_path / "run", "--rollout-workers", "2", "--backend", "ray",
                                  "--address", "headnode"), "Ray address 'headnode' is not HOST:PORT")
