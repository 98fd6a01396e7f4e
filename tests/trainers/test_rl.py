import json

import pytest

from mixgail.checkpoint import load_checkpoint
from mixgail.errors import MixgailError
from mixgail.evaluation import evaluate
from mixgail.logging import TIME_PREFIX, read_progress
from mixgail.nets.policy import Policy
from mixgail.trainers.rl import train_expert
from mixgail.trainers.rl_config import ExpertConfig


def tiny(algo, **kw):
    base = dict(algo=algo, steps=1024, num_envs=2, rollout_steps=128, eval_every=512,
                eval_episodes=1, checkpoint_every=512, hidden=(16, 16))
    base.update(kw)
    return ExpertConfig.for_env("Pendulum-v1", **base)


def without_time(rows):
    return [{k: v for k, v in r.items() if not k.startswith(TIME_PREFIX)} for r in rows]


@pytest.mark.parametrize("algo", ["ppo", "trpo"])
def test_outputs_and_determinism(tmp_path, algo):
    a = train_expert(tiny(algo, seed=3), tmp_path / "a")
    train_expert(tiny(algo, seed=3), tmp_path / "b")
    train_expert(tiny(algo, seed=4), tmp_path / "c")
    rows_a = read_progress(tmp_path / "a" / "progress.csv")
    rows_b = read_progress(tmp_path / "b" / "progress.csv")
    rows_c = read_progress(tmp_path / "c" / "progress.csv")
    assert without_time(rows_a) == without_time(rows_b)  # same seed, same file
    assert without_time(rows_a) != without_time(rows_c)
    assert len(rows_a) == 4 and rows_a[-1]["env_steps"] == "1024"
    for column in ("env_steps", "eval_return", "rollout/ep_return", "policy/kl", "time/sps",
                   "critic/env/explained_var"):
        assert column in rows_a[0]
    assert rows_a[0]["eval_return"] == "nan" and rows_a[1]["eval_return"] != "nan"
    assert json.loads((tmp_path / "a" / "config.json").read_text())["algo"] == algo
    names = sorted(p.name for p in (tmp_path / "a" / "checkpoints").iterdir())
    assert names == ["policy_0.pt", "policy_1024.pt", "policy_512.pt"]
    assert a == tmp_path / "a" / "policy.pt"
    policy = Policy.load(a, env_id="Pendulum-v1")
    assert policy.metadata["env_steps"] == 1024
    assert load_checkpoint(tmp_path / "a" / "state.pt", kind="expert_state")["env_steps"] == 1024
    assert any((tmp_path / "a" / "tb").iterdir())


def test_the_best_evaluated_policy_is_kept(tmp_path):
    train_expert(tiny("ppo", seed=3, steps=2048, eval_every=256), tmp_path)
    rows = [r for r in read_progress(tmp_path / "progress.csv") if r["eval_return"] != "nan"]
    best = max(rows, key=lambda r: float(r["eval_return"]))
    policy = Policy.load(tmp_path / "policy_best.pt", env_id="Pendulum-v1")
    assert policy.metadata["env_steps"] == int(best["env_steps"])
    assert policy.metadata["eval_return"] == pytest.approx(float(best["eval_return"]))
    # It is that policy: evaluated again on the same episodes it scores the same.
    config = tiny("ppo", seed=3)
    again = evaluate(config.env, policy, range(config.eval_seed, config.eval_seed + config.eval_episodes))
    assert again["return_mean"] == pytest.approx(float(best["eval_return"]))


def test_resume_continues_from_the_saved_state(tmp_path):
    train_expert(tiny("ppo", steps=512), tmp_path)
    config = tiny("ppo", steps=1024)
    train_expert(config, tmp_path, resume=True)
    rows = read_progress(tmp_path / "progress.csv")
    assert [r["env_steps"] for r in rows] == ["256", "512", "768", "1024"]
    assert [r["iteration"] for r in rows] == ["1", "2", "3", "4"]
    assert Policy.load(tmp_path / "policy.pt").metadata["env_steps"] == 1024


def test_invalid_config_is_rejected_before_writing(tmp_path):
    with pytest.raises(MixgailError, match="steps"):
        train_expert(tiny("ppo", steps=0), tmp_path / "x")
    with pytest.raises(MixgailError, match="optimizer"):
        train_expert(tiny("sac"), tmp_path / "x")
    assert not (tmp_path / "x").exists()


@pytest.mark.slow
def test_short_ppo_run_improves_on_the_true_reward(tmp_path):
    # minibatches of 128 (the preset uses 64) halve the update cost and still learn
    config = ExpertConfig.for_env("Pendulum-v1", algo="ppo", steps=40960, seed=0, eval_every=0,
                                  eval_episodes=2, checkpoint_every=40960,
                                  ppo={"minibatch_size": 128})
    final = train_expert(config, tmp_path)
    untrained = Policy.load(tmp_path / "checkpoints" / "policy_0.pt")
    before = evaluate("Pendulum-v1", untrained, range(123, 131))["return_mean"]
    after = evaluate("Pendulum-v1", Policy.load(final), range(123, 131))["return_mean"]
    # an untrained policy scores about -1100; these 40k steps reach about -210 (seed 0)
    assert after > before + 500 and after > -400, (before, after)


def test_the_trainer_runs_the_optimisers_registry_entry(monkeypatch, tmp_path):
    """Issue 30 item 2: ExpertTrainer names no optimiser; the config's picks an OPTIMIZERS entry
    (the adversarial runs' registry) whose make_expert builds the update it runs."""
    import dataclasses

    from mixgail.trainers import optimizers
    from mixgail.trainers.expert_updates import TRPOExpertUpdate
    from mixgail.trainers.rl import ExpertTrainer

    calls: list[int] = []

    class Counted(TRPOExpertUpdate):
        def step(self, *args, **kw):
            calls.append(args[-1])
            return super().step(*args, **kw)

    entry = dataclasses.replace(optimizers.OPTIMIZERS["trpo"], make_expert=Counted)
    monkeypatch.setitem(optimizers.OPTIMIZERS, "trpo", entry)
    trainer = ExpertTrainer(tiny("trpo", steps=512))
    try:
        assert isinstance(trainer.update, Counted)
        trainer.iterate()
        trainer.iterate()
    finally:
        trainer.close()
    assert calls == [256, 512]  # env steps done, the batch's included
