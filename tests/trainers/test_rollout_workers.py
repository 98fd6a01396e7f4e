"""Rollout workers (issue 17): one worker is the default run, N workers resume exactly, a
two-node Ray cluster gives what N local processes give, and no worker outlives its run."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from mixgail.data.collect import collect
from mixgail.data.demonstrations import Demonstrations, save_demonstrations
from mixgail.errors import MixgailError
from mixgail.trainers.adversarial import AdversarialTrainer
from mixgail.trainers.config import AdversarialConfig

RCCAR = "mixgail/RCCar-v0"


@pytest.fixture(scope="module")
def rccar_data() -> tuple[Demonstrations, Demonstrations]:
    expert = collect(RCCAR, "scripted", 600, "expert", seed=0, num_envs=2)
    negative = collect(RCCAR, "scripted", 300, "negative", seed=1, noise=1.0, crashed_only=True, num_envs=2)
    return expert, negative


def _config(**kw) -> AdversarialConfig:
    base = dict(algo="mixgail", env=RCCAR, steps=4 * 4 * 32, seed=3, num_envs=4, rollout_steps=32,
                eval_every=256, eval_episodes=2, checkpoint_every=2, critic_epochs=2, disc_minibatch=64)  # fmt: skip
    base.update(kw)
    return AdversarialConfig(**base)


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return [{k: v for k, v in r.items() if not k.startswith("time/")} for r in csv.DictReader(f)]


def _weights(trainer: AdversarialTrainer) -> dict[str, torch.Tensor]:
    return {f"{name}.{k}": v for name, module in (("policy", trainer.policy), ("critic", trainer.critic),
                                                   ("disc", trainer.disc))
            for k, v in module.state_dict().items() if isinstance(v, torch.Tensor)}  # fmt: skip


def _assert_same_weights(a: dict[str, torch.Tensor], b: dict[str, torch.Tensor]) -> None:
    assert a.keys() == b.keys()
    for key in a:
        assert torch.equal(a[key], b[key]), key


def _train(config: AdversarialConfig, data, out: Path | None = None, **kw) -> dict[str, torch.Tensor]:
    trainer = AdversarialTrainer(config, *data, out, **kw)
    try:
        trainer.train()
        return _weights(trainer)
    finally:
        trainer.close()


def test_one_worker_is_the_default_run(tmp_path, rccar_data) -> None:
    """Worker 0 seeds its envs and its sampling like the learner's own rollout, and the learner
    merges the normaliser from the same rows in the same order: bit for bit the same run."""
    own = _train(_config(), rccar_data, tmp_path / "own")
    one = _train(_config(rollout_workers=1), rccar_data, tmp_path / "one")
    _assert_same_weights(own, one)
    assert _rows(tmp_path / "own" / "progress.csv") == _rows(tmp_path / "one" / "progress.csv")


def test_resume_with_workers_equals_uninterrupted(tmp_path, pendulum_expert, pendulum_negative) -> None:
    """Pendulum-v1 has no env snapshot, so the workers' envs are reset at every checkpoint and
    again on resume; their RNG and episode state travel in the checkpoint (one entry each)."""
    kw = dict(env="Pendulum-v1", num_envs=3, rollout_steps=64, eval_every=384, steps=4 * 3 * 64, rollout_workers=2)
    data = (pendulum_expert, pendulum_negative)
    full = tmp_path / "full"
    uninterrupted = _train(_config(**kw), data, full)
    part = tmp_path / "part"
    _train(_config(**{**kw, "steps": 2 * 3 * 64}), data, part)  # killed after its checkpoint at iteration 2
    resumed = AdversarialTrainer(_config(**kw), *data, part)
    try:
        resumed.resume()
        resumed.train()
        _assert_same_weights(uninterrupted, _weights(resumed))
    finally:
        resumed.close()
    assert _rows(part / "progress.csv") == _rows(full / "progress.csv")
    state = torch.load(part / "checkpoint.pt", weights_only=True)
    assert len(state["rollout_workers"]) == 2 and "rollout" not in state


def test_a_checkpoint_of_another_worker_count_is_refused(tmp_path, rccar_data) -> None:
    _train(_config(steps=256, rollout_workers=2), rccar_data, tmp_path / "run")
    trainer = AdversarialTrainer(_config(rollout_workers=1), *rccar_data, tmp_path / "run")
    try:
        with pytest.raises(MixgailError, match="other settings .rollout_workers 2 -> 1."):
            trainer.resume()
    finally:
        trainer.close()


def _children_of(pid: int) -> list[int]:
    """Every descendant of ``pid`` (from /proc)."""
    parents: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as f:
                    ppid = int(f.read().rsplit(")", 1)[1].split()[1])
            except (OSError, ValueError, IndexError):
                continue
            parents.setdefault(ppid, []).append(int(entry))
    out, todo = [], [pid]
    while todo:
        for child in parents.get(todo.pop(), []):
            out.append(child)
            todo.append(child)
    return out


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _wait_gone(pids: list[int], timeout: float = 30.0) -> list[int]:
    deadline = time.monotonic() + timeout
    alive = list(pids)
    while alive and time.monotonic() < deadline:
        alive = [p for p in alive if _alive(p)]
        time.sleep(0.05)
    return alive


def test_workers_end_with_close_and_with_a_failed_start(rccar_data) -> None:
    trainer = AdversarialTrainer(_config(rollout_workers=2), *rccar_data)
    workers = [pid for _, pid in trainer.rollouts.pool.call("where")]
    assert len(set(workers)) == 2 and os.getpid() not in workers and all(map(_alive, workers))
    trainer.close()
    assert not _wait_gone(workers)
    with pytest.raises(MixgailError, match="the rollout workers have been closed"):
        trainer.iterate()
    # A trainer that fails after its workers started (the data does not fit the env) ends them.
    before = set(_children_of(os.getpid()))  # the fork server stays for the next pool
    with pytest.raises(MixgailError, match="observations have shape"):
        AdversarialTrainer(_config(rollout_workers=2, env="mixgail/Racing-v0"), *rccar_data)
    assert not _wait_gone([p for p in _children_of(os.getpid()) if p not in before])


def test_a_worker_error_is_one_line_naming_the_worker(rccar_data) -> None:
    with pytest.raises(MixgailError, match=r"^rollout worker 0: .*unexpected keyword|^rollout worker 0: .*no_such"):
        AdversarialTrainer(_config(rollout_workers=2, env_kwargs={"no_such_setting": 1}), *rccar_data)


# -------------------------------------------------------------------------- signals of the parent
def _train_command(expert: Path, negative: Path, out: Path, env: str, *extra: str) -> list[str]:
    return [sys.executable, "-m", "mixgail", "train", "--algo", "mixgail", "--env", env, "--expert", str(expert),
            "--negative", str(negative), "--steps", "100000000", "--num-envs", "4", "--rollout-steps", "64",
            "--eval-every", "100000000", "--eval-episodes", "1", "--out", str(out), "-q",
            "--rollout-workers", "2", *extra]  # fmt: skip


def _saved(tmp: Path, env: str, pairs: int) -> tuple[Path, Path]:
    expert = collect(env, "scripted", pairs, "expert", seed=0, num_envs=2)
    negative = collect(env, "scripted", pairs, "negative", seed=1, noise=1.0, num_envs=2)
    return save_demonstrations(expert, tmp / "expert"), save_demonstrations(negative, tmp / "negative")


def _started(command: list[str], out: Path) -> subprocess.Popen:
    """``command`` started in a session of its own (a process group, as a terminal gives)."""
    return subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)


def _signal_when_training(runs: dict[str, tuple[subprocess.Popen, Path]], min_children: int) -> dict[str, tuple[int, list[int]]]:
    """Wait until each run trains (2 progress rows), signal it ("SIGTERM": `kill PID`, the learner
    alone; "SIGINT": Ctrl-C, the whole process group); returns each exit status and every
    process the run had started."""
    out: dict[str, tuple[int, list[int]]] = {}
    try:
        children = {}
        deadline = time.monotonic() + 240.0
        for how, (proc, run_dir) in runs.items():
            while time.monotonic() < deadline and proc.poll() is None:
                progress = run_dir / "progress.csv"
                if progress.exists() and len(progress.read_text().splitlines()) >= 3:
                    break
                time.sleep(0.2)
            assert proc.poll() is None, proc.stderr.read().decode()
            children[how] = _children_of(proc.pid)
            assert len(children[how]) >= min_children, children[how]
        for how, (proc, _) in runs.items():
            if how == "SIGTERM":
                proc.send_signal(signal.SIGTERM)
            else:
                os.killpg(proc.pid, signal.SIGINT)
        for how, (proc, _) in runs.items():
            out[how] = (proc.wait(timeout=120), children[how])
        return out
    finally:
        for proc, _ in runs.values():
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()


EXIT = {"SIGTERM": -signal.SIGTERM, "SIGINT": 130}


def test_no_worker_outlives_a_signalled_run(tmp_path) -> None:
    """Killed alone (SIGTERM), the learner's workers see their pipe close and end; on Ctrl-C the
    workers ignore the SIGINT and the learner closes them on its way out. Both runs at once."""
    expert, negative = _saved(tmp_path, RCCAR, 300)
    runs = {how: (_started(_train_command(expert, negative, tmp_path / how, RCCAR), tmp_path / how), tmp_path / how)
            for how in EXIT}  # fmt: skip
    for how, (code, children) in _signal_when_training(runs, min_children=2).items():
        assert code == EXIT[how], how
        assert not _wait_gone(children), f"{how}: rollout workers survived the run"


def _torcs_reason() -> str | None:
    from mixgail.envs.torcs.install import unavailable_reason

    return unavailable_reason()


@pytest.mark.slow
@pytest.mark.skipif(_torcs_reason() is not None, reason=f"TORCS unavailable: {_torcs_reason()}")
def test_no_torcs_process_or_folder_outlives_a_signalled_run(tmp_path) -> None:
    """Each worker's TORCS processes and their /dev/shm folders (named by the worker's pid) go
    with it, whether the learner is killed alone (SIGTERM) or with its group (Ctrl-C)."""
    expert, negative = _saved(tmp_path, "mixgail/Torcs-v0", 300)
    runs = {how: (_started(_train_command(expert, negative, tmp_path / how, "mixgail/Torcs-v0"), tmp_path / how),
                  tmp_path / how) for how in EXIT}  # fmt: skip
    root = "/dev/shm" if os.path.isdir("/dev/shm") else "/tmp"
    for how, (code, children) in _signal_when_training(runs, min_children=2 + 4).items():  # 2 workers, 4 torcs-bin
        assert code == EXIT[how], how
        assert not _wait_gone(children), f"{how}: rollout workers or their TORCS processes survived the run"
        left = [name for name in os.listdir(root) if name.startswith("mixgail-torcs-")
                and int(name.split("-")[2]) in children]  # fmt: skip
        assert not left, f"{how}: TORCS folders left behind: {left}"


# ------------------------------------------------------------------------------ a Ray cluster
class _Deadline:
    """Raise TimeoutError in this (main) thread after ``seconds``: Ray's start-up stays bounded."""

    def __init__(self, seconds: float, what: str) -> None:
        self.seconds, self.what = seconds, what

    def _expired(self, signum, frame):
        raise TimeoutError(f"{self.what} took more than {self.seconds:g} s")

    def __enter__(self):
        self._previous = signal.signal(signal.SIGALRM, self._expired)
        signal.setitimer(signal.ITIMER_REAL, self.seconds)
        return self

    def __exit__(self, *exc):
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, self._previous)


def _parent(pid: int) -> int:
    with open(f"/proc/{pid}/stat") as f:
        return int(f.read().rsplit(")", 1)[1].split()[1])


@pytest.mark.slow
def test_a_two_node_ray_cluster_gives_what_local_processes_give(tmp_path, rccar_data) -> None:
    """Issue 17: the same seed and N give the same run on one machine and on a cluster. Two
    Ray nodes on this machine (ray.cluster_utils.Cluster), one worker on each, against two
    local processes: equal weights and progress after 3,072 env steps of MixGAIL on RCCar-v0."""
    pytest.importorskip("ray")
    from ray.cluster_utils import Cluster

    kw = dict(steps=3 * 4 * 256, rollout_steps=256, eval_every=1024, rollout_workers=2)
    local = _train(_config(**kw), rccar_data, tmp_path / "local")
    with _Deadline(180, "starting a two-node Ray cluster"):
        cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1, "include_dashboard": False})
        cluster.add_node(num_cpus=1)
    try:
        with _Deadline(300, "the run on the Ray cluster"):
            trainer = AdversarialTrainer(_config(**kw, rollout_backend="ray"), *rccar_data, tmp_path / "ray",
                                         ray_address=cluster.address)
            try:
                # Each node's raylet starts its own workers: two parents, one actor on each node.
                assert len({_parent(pid) for _, pid in trainer.rollouts.pool.call("where")}) == 2
                trainer.train()
                _assert_same_weights(local, _weights(trainer))
            finally:
                trainer.close()
    finally:
        cluster.shutdown()
    assert _rows(tmp_path / "ray" / "progress.csv") == _rows(tmp_path / "local" / "progress.csv")
