"""The run driver: its schedules on a stand-in learner, state composition, the evaluation
stats, and checkpoints in the layout written before the driver (they must keep resuming)."""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

import pytest
import torch

from mixgail.checkpoint import load_checkpoint, save_checkpoint
from mixgail.errors import MixgailError
from mixgail.logging import read_progress
from mixgail.trainers.driver import (
    Attributes,
    GeneratorState,
    RunDriver,
    RunPlan,
    StateParts,
    evaluation_stats,
)
from mixgail.trainers.rollouts import checkpoint_reset_seed


class _Policy:
    def save(self, path: Path, metadata: dict[str, Any]) -> None:
        torch.save({"metadata": metadata}, path)


class _Rollouts:
    """Records the episode cuts the driver schedules."""

    has_env_state = False

    def __init__(self) -> None:
        self.cuts: list[int] = []

    def end_episodes_after_next_collect(self, seed: int) -> None:
        self.cuts.append(seed)


class _Counting:
    """A learner that adds ``per`` steps an iteration and logs its iteration."""

    def __init__(self, budget: int, per: int, rollouts: _Rollouts | None = None) -> None:
        self.policy, self.rollouts = _Policy(), rollouts
        self.iteration, self.done, self.budget, self.per, self.seed = 0, 0, budget, per, 5
        self.started = 0

    steps_done = property(lambda self: self.done)
    steps_per_iteration = property(lambda self: self.per)

    def start(self) -> dict[str, float]:
        self.started += 1
        return {"loss": 1.0}

    def iterate(self) -> dict[str, float]:
        self.iteration += 1
        self.done += self.per
        return {"loss": 1.0 / (1 + self.iteration)}

    def log_head(self) -> dict[str, float]:
        return {"env_steps": float(self.done), "iteration": float(self.iteration), "eval_return": math.nan}

    def run_config(self) -> dict[str, Any]:
        return {"budget": self.budget}

    def checkpoint_config(self) -> dict[str, Any]:
        return {"per": self.per}

    def check_resumable(self, state: dict[str, Any], path: Path) -> None:
        if state["config"] != {"per": self.per}:
            raise MixgailError(f"{path}: another configuration")

    def policy_metadata(self) -> dict[str, Any]:
        return {"env_steps": self.done}

    def on_checkpoint(self, out_dir: Path) -> None:
        pass

    def state_parts(self) -> StateParts:
        return StateParts().merge(Attributes(self, iteration=int, done=int))


class _Scores:
    """An evaluation that scores the iteration (no env)."""

    def __init__(self, learner: _Counting) -> None:
        self.learner, self.calls = learner, []

    def __call__(self, policy: Any) -> dict[str, float]:
        self.calls.append(self.learner.done)
        return {"eval_return": float(self.learner.iteration)}


def _driver(tmp: Path | None, learner: _Counting, **plan: Any) -> tuple[RunDriver, _Scores]:
    scores = _Scores(learner)
    spec = dict(kind="counting", checkpoint_file="checkpoint.pt", eval_every=4, eval_at_start=True, checkpoint_every=2)
    return RunDriver(learner, RunPlan(**{**spec, **plan}), scores, tmp), scores


def test_schedules_rows_and_time_keys(tmp_path: Path) -> None:
    learner = _Counting(budget=10, per=3)
    driver, scores = _driver(tmp_path, learner)
    seen: list[dict[str, Any]] = []
    driver.progress = seen.append
    assert driver.run() == {"eval_return": 4.0}
    # Evaluations before training, at the first progress past each multiple of 4, at the end.
    assert scores.calls == [0, 6, 9, 12]
    rows = read_progress(tmp_path / "progress.csv")
    assert [r["env_steps"] for r in rows] == ["0.0", "3.0", "6.0", "9.0", "12.0"]
    assert [r["eval_return"] for r in rows] == ["0.0", "nan", "2.0", "3.0", "4.0"]
    assert list(rows[0])[:3] == ["env_steps", "iteration", "eval_return"]
    assert all("time/elapsed" in r for r in rows) and rows[0]["time/sps"] == "" and float(rows[1]["time/sps"]) > 0
    assert seen[0]["loss"] == 1.0 and len(seen) == 5  # the sink gets every row, start()'s stats first
    # Checkpoints at iterations 2 and 4 (the end): the last one holds the end.
    state = load_checkpoint(tmp_path / "checkpoint.pt", kind="counting")
    assert state["done"] == 12 and state["iteration"] == 4 and state["next_eval"] == 16
    assert (tmp_path / "policy.pt").exists() and (tmp_path / "config.json").exists()


def test_resume_drops_later_rows_and_continues(tmp_path: Path) -> None:
    full = tmp_path / "full"
    _driver(full, _Counting(budget=18, per=3))[0].run()
    part = tmp_path / "part"
    _driver(part, _Counting(budget=9, per=3))[0].run()  # checkpoints at iterations 2 and 3 (the end)
    # A row logged after the checkpoint (a run killed before its next one) is dropped on resume.
    with (part / "progress.csv").open("a", newline="") as f:
        csv.writer(f).writerow(["12.0", "4.0", "nan"])
    learner = _Counting(budget=18, per=3)
    driver, _ = _driver(part, learner)
    driver.resume()
    assert (learner.iteration, learner.done) == (3, 9)
    driver.run()
    assert learner.started == 0  # start() belongs to a fresh run only
    strip = lambda rows: [{k: v for k, v in r.items() if not k.startswith("time/")} for r in rows]  # noqa: E731
    assert strip(read_progress(part / "progress.csv")) == strip(read_progress(full / "progress.csv"))
    with pytest.raises(MixgailError, match="another configuration"):
        _driver(part, _Counting(budget=18, per=2))[0].resume()
    with pytest.raises(MixgailError, match="nothing to resume"):
        _driver(tmp_path / "empty", _Counting(budget=18, per=3))[0].resume()


def test_checkpoints_by_steps_keep_their_next_point(tmp_path: Path) -> None:
    learner = _Counting(budget=20, per=3)
    driver, _ = _driver(tmp_path, learner, checkpoint_every=5, checkpoint_unit="steps", eval_at_start=False,
                        keep_best=True)
    saved: list[int] = []
    driver.save_checkpoint = lambda: saved.append(learner.done)  # type: ignore[method-assign]
    driver.run()
    assert saved == [6, 12, 15, 21]  # the first progress past 5, 10, 15 and the end
    assert driver.next_checkpoint == 25 and driver.best_eval == 7.0
    best = torch.load(tmp_path / "policy_best.pt", weights_only=True)["metadata"]
    assert best == {"env_steps": 21, "eval_return": 7.0}
    assert set(driver.state_dict()) >= {"next_checkpoint", "best_eval", "next_eval", "elapsed"}


def test_episodes_are_cut_before_checkpoint_iterations_of_envs_without_snapshots() -> None:
    rollouts = _Rollouts()
    learner = _Counting(budget=15, per=3, rollouts=rollouts)
    _driver(None, learner, cut_episodes_at_checkpoints=True)[0].run()
    # Before iterations 2 and 4 (checkpoint_every 2) and 5 (the end of the budget).
    assert rollouts.cuts == [checkpoint_reset_seed(5, i) for i in (2, 4, 5)]
    rollouts.has_env_state = True
    snapshot = _Counting(budget=15, per=3, rollouts=rollouts)
    _driver(None, snapshot, cut_episodes_at_checkpoints=True)[0].run()
    assert len(rollouts.cuts) == 3  # an env with snapshots is saved instead


def test_state_parts_compose_and_refuse_clashes() -> None:
    class Box:
        value = 1

    box, gen = Box(), torch.Generator().manual_seed(3)
    parts = StateParts().add("gen", GeneratorState(gen)).merge(Attributes(box, {"extra": 7.0}, value=int, extra=float))
    box.extra = 2.5
    state = parts.state_dict()
    assert set(state) == {"gen", "value", "extra"}
    expected = torch.rand(2, generator=gen)
    box.value = 9
    parts.load_state_dict({"gen": state["gen"], "value": 1})  # an older file without "extra"
    assert box.value == 1 and box.extra == 7.0 and torch.equal(torch.rand(2, generator=gen), expected)
    StateParts().add("gen", GeneratorState(gen), optional=True).load_state_dict({"gen": None})  # left as it is
    with pytest.raises(ValueError, match="written twice: value"):
        StateParts().merge(Attributes(box, value=int)).merge(Attributes(box, value=int)).state_dict()


def test_one_evaluation_to_stats_for_every_kind() -> None:
    class Reference:
        def scale(self, ret: float) -> float:
            return ret / 10

    result = {"return_mean": -5.0, "return_std": 1.0, "length_mean": 20.0, "episodes": 2, "returns": [-4.0, -6.0],
              "lengths": [20, 20], "progress_mean": 0.5, "crashed_mean": 0.0, "crash_rate": 0.0}
    assert evaluation_stats(result, Reference()) == {
        "eval_return": -5.0, "scaled_performance": -0.5, "eval/return_std": 1.0, "eval/length_mean": 20.0,
        "eval/episodes": 2.0, "eval/progress_mean": 0.5, "eval/crashed_mean": 0.0, "eval/crash_rate": 0.0,
    }
    assert evaluation_stats(result, expert_names=True) == {
        "eval_return": -5.0, "eval/return_std": 1.0, "eval/ep_length": 20.0, "eval/progress": 0.5, "eval/crashed": 0.0,
    }


# ------------------------------------------------------------------ checkpoints from before the driver
# The entries checkpoint.pt of a MixGAIL run on an env without snapshots has always had; the
# driver composes exactly these, so files written before it load unchanged (and the other way).
ADVERSARIAL_ENTRIES = {
    "config", "cor", "critic", "critic_gen", "critic_opt", "disc", "disc_gen", "disc_opt", "elapsed", "env_state",
    "env_steps", "eta", "gail", "iteration", "kind", "mixgail_checkpoint", "next_eval", "policy", "policy_optimizer",
    "prev_initial_values", "rng", "rollout",
}
# state.pt of an expert run before the driver: no episode state, the sampling generator alone.
OLD_EXPERT_ENTRIES = {
    "best_eval", "config", "critic", "elapsed", "env_steps", "iteration", "kind", "mixgail_checkpoint",
    "next_checkpoint", "next_eval", "optimizer", "policy", "return_scaler", "rng", "rollout_generator",
    "shuffle_generator",
}


def _strip(path: Path) -> list[dict[str, str]]:
    return [{k: v for k, v in r.items() if not k.startswith("time/")} for r in read_progress(path)]


def test_an_adversarial_checkpoint_keeps_its_layout_and_one_without_the_optimizer_resumes(
    tmp_path: Path, pendulum_expert, pendulum_negative
) -> None:
    from mixgail.trainers.adversarial import AdversarialTrainer
    from mixgail.trainers.config import AdversarialConfig

    kw = dict(algo="mixgail", env="Pendulum-v1", seed=3, num_envs=2, rollout_steps=32, eval_every=128, eval_episodes=1,
              checkpoint_every=2, critic_epochs=1, disc_minibatch=64, policy_hidden=(8,), critic_hidden=(8,),
              disc_hidden=(8,))
    full = tmp_path / "full"
    AdversarialTrainer(AdversarialConfig(**kw, steps=4 * 64), pendulum_expert, pendulum_negative, full).train()
    part = tmp_path / "part"
    AdversarialTrainer(AdversarialConfig(**kw, steps=2 * 64), pendulum_expert, pendulum_negative, part).train()
    state = load_checkpoint(part / "checkpoint.pt", kind="adversarial-run")
    assert set(state) == ADVERSARIAL_ENTRIES
    # A checkpoint from before the optimiser interface (TRPO keeps no state): it resumes exactly.
    del state["policy_optimizer"]
    save_checkpoint(part / "checkpoint.pt", {k: v for k, v in state.items() if k != "mixgail_checkpoint"})
    resumed = AdversarialTrainer(AdversarialConfig(**kw, steps=4 * 64), pendulum_expert, pendulum_negative, part)
    resumed.resume()
    resumed.train()
    assert _strip(part / "progress.csv") == _strip(full / "progress.csv")


def _expert(env: str, steps: int):
    from mixgail.trainers.rl_config import ExpertConfig

    # anneal_lr off: the annealed rate depends on the budget, which the killed run had smaller.
    return ExpertConfig.for_env(env, algo="ppo", steps=steps, seed=3, num_envs=2, rollout_steps=64, eval_every=128,
                                eval_episodes=1, checkpoint_every=128, hidden=(8,), anneal_lr=False)


def _to_old_layout(path: Path) -> None:
    """Rewrite a state.pt in the layout expert runs wrote before the driver."""
    state = load_checkpoint(path, kind="expert_state")
    state["rollout_generator"] = state.pop("rollout")["generator"]
    del state["env_state"]
    save_checkpoint(path, {k: v for k, v in state.items() if k != "mixgail_checkpoint"})
    assert set(load_checkpoint(path)) == OLD_EXPERT_ENTRIES


def test_an_expert_state_from_before_the_driver_resumes_as_it_always_did(tmp_path: Path) -> None:
    """Pendulum-v1 has no snapshots: a resumed expert run restarts its episodes, from the old
    layout and from the new one alike."""
    from mixgail.trainers.rl import train_expert

    for name in ("old", "new"):
        train_expert(_expert("Pendulum-v1", 256), tmp_path / name)
    _to_old_layout(tmp_path / "old" / "state.pt")
    for name in ("old", "new"):
        train_expert(_expert("Pendulum-v1", 512), tmp_path / name, resume=True)
    assert _strip(tmp_path / "old" / "progress.csv") == _strip(tmp_path / "new" / "progress.csv")
    assert [r["env_steps"] for r in read_progress(tmp_path / "new" / "progress.csv")] == ["128", "256", "384", "512"]


def test_expert_resume_is_exact_on_an_env_with_snapshots(tmp_path: Path) -> None:
    from mixgail.trainers.rl import train_expert

    train_expert(_expert("mixgail/RCCar-v0", 512), tmp_path / "full")
    train_expert(_expert("mixgail/RCCar-v0", 256), tmp_path / "part")
    assert load_checkpoint(tmp_path / "part" / "state.pt")["env_state"] is not None
    train_expert(_expert("mixgail/RCCar-v0", 512), tmp_path / "part", resume=True)
    assert _strip(tmp_path / "part" / "progress.csv") == _strip(tmp_path / "full" / "progress.csv")
    from mixgail.nets.policy import Policy

    full, part = (Policy.load(tmp_path / name / "policy.pt").state_dict() for name in ("full", "part"))
    torch.testing.assert_close(part, full, rtol=0, atol=0)  # bit-identical weights
