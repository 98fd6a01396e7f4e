"""ConsoleProgress: a sink of the run log; a bar on a terminal, compact lines elsewhere (issue 14)."""

from __future__ import annotations

import io
import warnings
from pathlib import Path

from mixgail.logging import RunLogger
from mixgail.progress import ConsoleProgress, format_duration


def test_line_log_prints_every_tenth_of_the_budget_and_the_last_row() -> None:
    stream = io.StringIO()
    progress = ConsoleProgress(1000, "gail", stream=stream, tty=False, interval_s=1e9)
    for steps in range(0, 1001, 25):  # 41 rows, 11 deciles (0%, 10%, ..., 100%)
        progress({"env_steps": float(steps), "scaled_performance": steps / 1000, "eta": 0.5, "time/sps": 2048.0})
    lines = stream.getvalue().splitlines()
    assert len(lines) == 11, lines
    assert lines[-1].startswith("gail: 1,000/1,000 env steps (100%), scaled 1.000, eta 0.5, 2,048 sps, ETA ")


def test_line_log_keeps_the_last_evaluation_and_ignores_nan() -> None:
    stream = io.StringIO()
    progress = ConsoleProgress(100, "x", stream=stream, tty=False, interval_s=0.0)
    progress({"env_steps": 10.0, "scaled_performance": 0.25})
    progress({"env_steps": 20.0, "scaled_performance": float("nan")})
    assert "scaled 0.250" in stream.getvalue().splitlines()[-1]


def test_bar_on_a_terminal(tmp_path: Path) -> None:
    stream = io.StringIO()
    with ConsoleProgress(100, "gail", stream=stream, tty=True) as progress:
        progress({"env_steps": 50.0, "scaled_performance": 0.5})
        progress({"env_steps": 100.0, "scaled_performance": 0.75})
    text = stream.getvalue()
    assert "100/100" in text and "scaled 0.750" in text


def test_run_logger_feeds_every_row_to_its_sinks(tmp_path: Path) -> None:
    rows: list[dict] = []
    with RunLogger(tmp_path, tensorboard=False, sinks=[rows.append]) as logger:
        logger.log({"env_steps": 1.0}, step=1)
        logger.log({"env_steps": 2.0, "eval_return": 3.0}, step=2)
    assert rows == [{"env_steps": 1.0}, {"env_steps": 2.0, "eval_return": 3.0}]


def test_format_duration() -> None:
    assert [format_duration(s) for s in (5, 95, 3725, float("nan"))] == ["5s", "1m35s", "1h02m", "?"]


def test_python_api_is_quiet_by_default_and_warns_on_a_no_op_train(
    pendulum_expert, pendulum_negative, capsys
) -> None:
    import mixgail

    run = mixgail.GAIL("Pendulum-v1", pendulum_expert, num_envs=2, rollout_steps=32, eval_every=64, eval_episodes=1)
    run.train(64)
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err == ""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        run.train(64)
    assert any("nothing to train: the run is at 64 env steps, the budget is 64" in str(w.message) for w in caught)


def test_python_api_progress_argument(pendulum_expert) -> None:
    import mixgail

    rows: list[dict] = []
    run = mixgail.GAIL("Pendulum-v1", pendulum_expert, num_envs=2, rollout_steps=32, eval_every=64,
                       eval_episodes=1, progress=rows.append)
    run.train(128)
    assert [r["env_steps"] for r in rows] == [0.0, 64.0, 128.0]
