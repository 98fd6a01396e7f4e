"""Sweeps: finished runs are skipped, unfinished ones resume, Ray gives the local table."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from mixgail.data.demonstrations import save_demonstrations
from mixgail.experiments.report import build_report, render_markdown
from mixgail.experiments.sweep import RunSpec, is_done, run_sweep
from mixgail.trainers.adversarial import AdversarialTrainer
from mixgail.trainers.config import AdversarialConfig


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory, pendulum_expert, pendulum_negative) -> Path:
    d = tmp_path_factory.mktemp("data")
    save_demonstrations(pendulum_expert, d / "expert")
    save_demonstrations(pendulum_negative, d / "negative")
    return d


def _specs(root: Path, data: Path, steps: int = 512, seeds: int = 2) -> list[RunSpec]:
    specs = []
    for label, algo in (("GAIL", "gail"), ("MixGAIL", "mixgail")):
        for seed in range(seeds):
            config = AdversarialConfig(
                label=label, algo=algo, env="Pendulum-v1", steps=steps, seed=seed, num_envs=4, rollout_steps=64,
                eval_every=256, eval_episodes=2, checkpoint_every=1, critic_epochs=1,
                expert=str(data / "expert"), negative=str(data / "negative") if algo == "mixgail" else "",
            )
            specs.append(RunSpec(str(root / label / f"seed_{seed}"), config.to_dict()))
    return specs


def _strip(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return [{k: v for k, v in row.items() if not k.startswith("time/")} for row in csv.DictReader(f)]


def test_local_sweep_runs_then_skips(tmp_path: Path, data_dir: Path) -> None:
    specs = _specs(tmp_path, data_dir)
    results = run_sweep(specs, workers=2, show_progress=False, log=lambda m: None)
    assert [r.status for r in results] == ["done"] * 4
    assert all(is_done(s.run_dir) for s in specs)
    again = run_sweep(specs, workers=2, show_progress=False, log=lambda m: None)
    assert [r.status for r in again] == ["skipped"] * 4
    report = build_report(tmp_path)
    assert [s.label for s in report.summaries] == ["GAIL", "MixGAIL"]


def test_unfinished_run_resumes_to_the_same_result(tmp_path: Path, data_dir: Path) -> None:
    (spec,) = [s for s in _specs(tmp_path / "a", data_dir, seeds=1) if "MixGAIL" in s.run_dir]
    run_sweep([spec], workers=1, show_progress=False, log=lambda m: None)
    # An interrupted twin: half the budget ran (checkpoint written, no done.json).
    twin_dir = tmp_path / "b" / "MixGAIL" / "seed_0"
    half = AdversarialConfig.from_dict({**spec.config, "steps": 256})
    from mixgail.data.demonstrations import load_demonstrations

    AdversarialTrainer(half, load_demonstrations(half.expert), load_demonstrations(half.negative), twin_dir).train()
    assert not is_done(twin_dir)
    (result,) = run_sweep([RunSpec(str(twin_dir), spec.config)], workers=1, show_progress=False, log=lambda m: None)
    assert result.status == "done"
    rows_full, rows_resumed = _strip(Path(spec.run_dir) / "progress.csv"), _strip(twin_dir / "progress.csv")
    assert [r["env_steps"] for r in rows_resumed] == [r["env_steps"] for r in rows_full]


def test_failed_run_is_retried_once_and_reported(tmp_path: Path, data_dir: Path) -> None:
    spec = _specs(tmp_path, data_dir, seeds=1)[0]
    broken = RunSpec(spec.run_dir, {**spec.config, "expert": str(tmp_path / "missing")})
    (result,) = run_sweep([broken], workers=1, show_progress=False, log=lambda m: None)
    assert result.status == "failed" and result.attempts == 2 and "missing" in result.message


def test_ray_backend_gives_the_local_table(tmp_path: Path, data_dir: Path) -> None:
    pytest.importorskip("ray")
    local, remote = tmp_path / "local", tmp_path / "ray"
    run_sweep(_specs(local, data_dir), backend="local", workers=2, show_progress=False, log=lambda m: None)
    results = run_sweep(_specs(remote, data_dir), backend="ray", workers=2, show_progress=False, log=lambda m: None)
    assert [r.status for r in results] == ["done"] * 4
    assert render_markdown(build_report(remote)) == render_markdown(build_report(local))


def test_ctrl_c_stops_cleanly_and_leaves_resumable_state(tmp_path: Path, data_dir: Path) -> None:
    """SIGINT to the sweep's process group (what Ctrl-C does): the sweep exits within seconds,
    no worker survives, and each started run keeps a checkpoint that a rerun resumes."""
    import json
    import os
    import signal
    import subprocess
    import sys
    import time

    specs = _specs(tmp_path / "runs", data_dir, steps=10**7, seeds=1)[:2]
    (tmp_path / "specs.json").write_text(json.dumps([{"run_dir": s.run_dir, "config": s.config} for s in specs]))
    script = (
        "import json, sys\n"
        "from mixgail.experiments.sweep import RunSpec, run_sweep\n"
        "if __name__ == '__main__':\n"
        f"    specs = [RunSpec(**d) for d in json.load(open({str(tmp_path / 'specs.json')!r}))]\n"
        "    run_sweep(specs, workers=2, show_progress=False)\n"
    )
    proc = subprocess.Popen([sys.executable, "-c", script], start_new_session=True,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    checkpoints = [Path(s.run_dir) / "checkpoint.pt" for s in specs]
    deadline = time.monotonic() + 120
    while not all(c.exists() for c in checkpoints) and time.monotonic() < deadline:
        time.sleep(0.5)
    assert all(c.exists() for c in checkpoints), "the runs never wrote a checkpoint"
    os.killpg(proc.pid, signal.SIGINT)
    output, _ = proc.communicate(timeout=60)
    assert proc.returncode != 0 and "interrupted" in output
    left = "?"
    for _ in range(40):  # nothing of the sweep's process group may be left after a few seconds
        time.sleep(0.25)
        left = subprocess.run(["ps", "-o", "pid,stat,args", "-g", str(proc.pid)], capture_output=True,
                              text=True).stdout.strip().splitlines()[1:]
        left = [line for line in left if " Z" not in line]
        if not left:
            break
    assert not left, left
    assert not any(is_done(s.run_dir) for s in specs)
    # The rerun resumes from the checkpoints (a small budget so that it finishes now).
    steps_before = [int(float(_strip(Path(s.run_dir) / "progress.csv")[-1]["env_steps"])) for s in specs]
    short = [RunSpec(s.run_dir, {**s.config, "steps": max(steps_before) + 256}) for s in specs]
    results = run_sweep(short, workers=2, show_progress=False, log=lambda m: None)
    assert [r.status for r in results] == ["done", "done"]


SWEEP_SCRIPT = (
    "import json, sys\n"
    "from mixgail.experiments.sweep import RunSpec, run_sweep\n"
    "if __name__ == '__main__':\n"
    "    specs = [RunSpec(**d) for d in json.load(open(sys.argv[1]))]\n"
    "    import inspect\n"
    "    grace = {'stop_grace': float(sys.argv[2])} if 'stop_grace' in inspect.signature(run_sweep).parameters else {}\n"
    "    try:\n"
    "        run_sweep(specs, workers=1, show_progress=False, **grace)\n"
    "    except KeyboardInterrupt:\n"
    "        print('interrupted', flush=True); sys.exit(130)\n"
)


@pytest.mark.parametrize("how", ["ctrl-c", "ctrl-c twice", "sigterm"])
def test_ctrl_c_cancels_runs_not_started(how: str, tmp_path: Path, data_dir: Path) -> None:
    """Three runs on one worker: after a Ctrl-C (SIGINT to the process group) the two runs
    not started never start, the running one stops after the grace period (at once on a
    second Ctrl-C, or on a SIGTERM sent to the sweep's process alone, as ``kill PID`` does)
    with its checkpoint, and nothing of the sweep is left running."""
    import json
    import os
    import signal
    import subprocess
    import sys
    import time

    specs = _specs(tmp_path / "runs", data_dir, steps=10**7, seeds=2)[:3]
    (tmp_path / "specs.json").write_text(json.dumps([{"run_dir": s.run_dir, "config": s.config} for s in specs]))
    grace = 3.0 if how == "ctrl-c" else 300.0
    stop = (lambda: os.kill(proc.pid, signal.SIGTERM)) if how == "sigterm" else (lambda: os.killpg(proc.pid, signal.SIGINT))
    proc = subprocess.Popen([sys.executable, "-c", SWEEP_SCRIPT, str(tmp_path / "specs.json"), str(grace)],
                            start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    first = Path(specs[0].run_dir) / "checkpoint.pt"
    try:
        deadline = time.monotonic() + 120
        while not first.exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        assert first.exists(), "the first run never wrote a checkpoint"
        stop()
        started = time.monotonic()
        if how == "ctrl-c twice":
            time.sleep(1.0)
            os.killpg(proc.pid, signal.SIGINT)
        output, _ = proc.communicate(timeout=60)
        took = time.monotonic() - started
    finally:  # nothing of a sweep that does not stop may outlive the test, nor its orphans
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.wait()
    assert proc.returncode == 130 and "2 run(s) not started are cancelled" in output, output
    assert took < (grace + 10 if how == "ctrl-c" else 10), took
    left: list[str] = []
    for _ in range(20):  # nothing of the sweep's process group may be left (the tracker exits last)
        left = subprocess.run(["ps", "-o", "pid,stat,args", "-g", str(proc.pid)], capture_output=True,
                              text=True).stdout.strip().splitlines()[1:]  # fmt: skip
        left = [line for line in left if " Z" not in line]
        if not left:
            break
        time.sleep(0.25)
    assert not left, left
    assert first.exists() and not any(Path(s.run_dir).exists() for s in specs[1:])


def test_expert_and_bc_runs_go_through_the_sweep(tmp_path: Path, data_dir: Path) -> None:
    """A spec names its kind: an expert run resumes from its state.pt, a BC run from its
    checkpoint.pt; both finish with done.json and are skipped the next time."""
    import dataclasses
    import json

    from mixgail.errors import MixgailError
    from mixgail.trainers.bc import train_bc
    from mixgail.trainers.bc_config import BCConfig
    from mixgail.trainers.rl import train_expert
    from mixgail.trainers.rl_config import ExpertConfig

    expert = ExpertConfig.for_env("Pendulum-v1", steps=256, seed=1, num_envs=2, rollout_steps=64, eval_every=128,
                                  eval_episodes=1, checkpoint_every=128, hidden=(8,))
    half = tmp_path / "expert"
    train_expert(dataclasses.replace(expert, steps=128), half)  # an interrupted run: its state.pt at 128
    bc = BCConfig(env="Pendulum-v1", expert=str(data_dir / "expert"), steps=20, eval_every=10, eval_episodes=1)
    train_bc(bc.replace(steps=10), tmp_path / "bc")  # interrupted too: its checkpoint.pt at 10
    first_rows = (tmp_path / "bc" / "progress.csv").read_text()  # timings included: kept by a resume
    specs = [RunSpec(str(half), dataclasses.asdict(expert), kind="expert"),
             RunSpec(str(tmp_path / "bc"), bc.to_dict(), kind="bc")]
    results = run_sweep(specs, workers=2, show_progress=False, log=lambda m: None)
    assert [r.status for r in results] == ["done", "done"], [r.message for r in results]
    assert [r["env_steps"] for r in _strip(half / "progress.csv")] == ["128", "256"]
    assert json.loads((half / "done.json").read_text())["final"]["env_steps"] == 256
    bc_rows = _strip(tmp_path / "bc" / "progress.csv")
    assert [r["bc_steps"] for r in bc_rows] == ["0.0", "10.0", "20.0"]
    assert (tmp_path / "bc" / "progress.csv").read_text().startswith(first_rows)
    assert results[1].final["bc_steps"] == 20 and "scaled_performance" in results[1].final
    again = run_sweep(specs, workers=2, show_progress=False, log=lambda m: None)
    assert [r.status for r in again] == ["skipped", "skipped"]
    with pytest.raises(MixgailError, match="unknown run kind 'sac'"):
        RunSpec(str(tmp_path / "x"), {}, kind="sac")
