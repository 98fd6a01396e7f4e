"""The adversarial loop end to end on Pendulum-v1 (small budgets): files, columns, resume."""

from __future__ import annotations

import csv
import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from mixgail.evaluation import eval_protocol

from mixgail.errors import MixgailError
from mixgail.trainers.adversarial import AdversarialTrainer
from mixgail.trainers.config import AdversarialConfig
from mixgail.trainers.factories import METHODS

REQUIRED_COLUMNS = [
    "env_steps", "eval_return", "scaled_performance", "eta", "disc/expert_acc", "disc/policy_acc",
    "reward/cor_mean", "policy/kl", "time/sps",
]


def _config(algo: str, **kw) -> AdversarialConfig:
    base = dict(
        algo=algo, env="Pendulum-v1", steps=4 * 4 * 64, seed=3, num_envs=4, rollout_steps=64,
        eval_every=512, eval_episodes=2, checkpoint_every=2, critic_epochs=2, disc_minibatch=128,
    )
    if "eta_decay" in METHODS[algo].settings:  # another method's setting is refused
        base["eta_decay"] = 0.9
    base.update(kw)
    return AdversarialConfig(**base)


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


@pytest.mark.parametrize("algo", ["gail", "mixgail", "mixgail-gradient"])
def test_run_writes_config_progress_and_policy(algo, tmp_path, pendulum_expert, pendulum_negative) -> None:
    out = tmp_path / algo
    negative = None if algo == "gail" else pendulum_negative
    AdversarialTrainer(_config(algo), pendulum_expert, negative, out).train()
    config = json.loads((out / "config.json").read_text())
    assert config["algo"] == algo
    # The fixed protocol and the dataset's score reference (restricted to the run's episodes)
    # are copied into config.json, and scaled performance uses exactly that reference.
    seeds = eval_protocol("Pendulum-v1", config["eval_episodes"]).seeds
    assert config["eval_seeds"] == list(seeds)
    reference = pendulum_expert.score_reference.restricted(seeds)
    assert config["score_reference"] == reference.to_dict()
    rows = _rows(out / "progress.csv")
    for r in rows:
        if r["eval_return"] not in ("", "nan"):
            assert float(r["scaled_performance"]) == pytest.approx(reference.scale(float(r["eval_return"])))
    assert set(REQUIRED_COLUMNS) <= set(rows[0])
    assert [float(r["env_steps"]) for r in rows] == [0, 256, 512, 768, 1024]
    evals = [r for r in rows if r["eval_return"] not in ("", "nan")]
    assert len(evals) >= 3 and all(math.isfinite(float(r["scaled_performance"])) for r in evals)
    cor = [float(r["reward/cor_mean"]) for r in rows[1:]]
    if algo == "mixgail":
        assert all(0 < c < 1 for c in cor)
    assert (out / "policy.pt").exists() and (out / "checkpoint.pt").exists() and (out / "tb").is_dir()
    etas = [float(r["eta"]) for r in rows[1:]]
    if algo == "gail":
        assert etas == [0.0] * 4
    elif algo == "mixgail-gradient":  # the eta each iteration used; decays after every policy step
        np.testing.assert_allclose(etas, [1.0, 0.9, 0.81, 0.729], rtol=1e-6)


def test_resume_equals_uninterrupted(tmp_path, pendulum_expert, pendulum_negative) -> None:
    full = tmp_path / "full"
    AdversarialTrainer(_config("mixgail"), pendulum_expert, pendulum_negative, full).train()
    # A "killed" run: stop after 2 iterations (a checkpoint is written at iteration 2) ...
    part = tmp_path / "part"
    first = AdversarialTrainer(_config("mixgail", steps=2 * 256), pendulum_expert, pendulum_negative, part)
    first.train()
    # ... then continue it to the full budget.
    second = AdversarialTrainer(_config("mixgail"), pendulum_expert, pendulum_negative, part)
    second.resume()
    second.train()
    strip = lambda rows: [{k: v for k, v in r.items() if not k.startswith("time/")} for r in rows]  # noqa: E731
    assert strip(_rows(part / "progress.csv")) == strip(_rows(full / "progress.csv"))


def test_bad_input(pendulum_expert, pendulum_negative) -> None:
    with pytest.raises(MixgailError, match="negative dataset"):
        AdversarialTrainer(_config("mixgail"), pendulum_expert, None)
    with pytest.raises(MixgailError, match="eta"):
        _config("mixgail", eta0=-1.0)
    with pytest.raises(MixgailError, match="alpha"):
        _config("mixgail", alpha=0.0)
    with pytest.raises(MixgailError, match="labelled"):
        AdversarialTrainer(_config("mixgail"), pendulum_negative, pendulum_expert)


def test_resume_equals_uninterrupted_on_a_native_batched_env(tmp_path) -> None:
    """RCCar-v0 saves its full state in the checkpoint (no reset at checkpoints)."""
    from mixgail.data.collect import collect

    expert = collect("mixgail/RCCar-v0", "scripted", 900, "expert", seed=0, num_envs=2)
    negative = collect("mixgail/RCCar-v0", "scripted", 300, "negative", seed=1, noise=1.0, crashed_only=True, num_envs=2)
    # The partial run ends on an evaluation step, as the full run does there (a killed run
    # has no extra end-of-budget evaluation either).
    kw = dict(env="mixgail/RCCar-v0", steps=6 * 4 * 32, num_envs=4, rollout_steps=32, eval_every=384,
              eval_episodes=2, checkpoint_every=3)
    full = tmp_path / "full"
    AdversarialTrainer(_config("mixgail", **kw), expert, negative, full).train()
    part = tmp_path / "part"
    AdversarialTrainer(_config("mixgail", **{**kw, "steps": 3 * 4 * 32}), expert, negative, part).train()
    resumed = AdversarialTrainer(_config("mixgail", **kw), expert, negative, part)
    resumed.resume()
    resumed.train()
    strip = lambda rows: [{k: v for k, v in r.items() if not k.startswith("time/")} for r in rows]  # noqa: E731
    assert strip(_rows(part / "progress.csv")) == strip(_rows(full / "progress.csv"))


STABILISERS = dict(disc_grad_penalty=10.0, disc_spectral_norm=True, disc_replay=3, disc_max_accuracy=0.55)
"""Every discriminator stabiliser on (issue 29), with a gate strict enough to skip in a short run
(and a D that learns fast enough, disc_lr 3e-3 and 2 epochs, to pass 0.55 within 6 iterations)."""


@pytest.mark.parametrize(("algo", "extra"), [
    ("gail", dict(disc_grad_penalty_target="wgan-gp", absorbing=True)),
    ("mixgail", dict(disc_grad_penalty_target="r1")),
])
def test_resume_with_the_discriminator_stabilisers_equals_uninterrupted(tmp_path, algo, extra) -> None:
    """The replay is saved in the checkpoint, spectral norm's vectors in D's state dict, the
    penalty's and the gate's draws come from D's generator: a killed and resumed run logs what an
    unstopped one does. With the entropy bonus (entropy_coef) on as well."""
    from mixgail.checkpoint import load_checkpoint
    from mixgail.data.collect import collect

    expert = collect("mixgail/RCCar-v0", "scripted", 900, "expert", seed=0, num_envs=2)
    negative = collect("mixgail/RCCar-v0", "scripted", 300, "negative", seed=1, noise=1.0, crashed_only=True, num_envs=2)
    negative = negative if algo != "gail" else None
    kw = dict(env="mixgail/RCCar-v0", steps=6 * 4 * 32, num_envs=4, rollout_steps=32, eval_every=384,
              eval_episodes=2, checkpoint_every=3, disc_minibatch=64, disc_lr=3e-3, disc_epochs=2, entropy_coef=0.01,
              **STABILISERS, **extra)
    full = tmp_path / "full"
    AdversarialTrainer(_config(algo, **kw), expert, negative, full).train()
    part = tmp_path / "part"
    AdversarialTrainer(_config(algo, **{**kw, "steps": 3 * 4 * 32}), expert, negative, part).train()
    state = load_checkpoint(part / "checkpoint.pt", kind="adversarial-run")
    assert [len(b["obs"]) for b in state["disc_replay"]["batches"]] == [128, 128, 128]  # K = 3 batches of 4 x 32
    resumed = AdversarialTrainer(_config(algo, **kw), expert, negative, part)
    resumed.resume()
    resumed.train()
    strip = lambda rows: [{k: v for k, v in r.items() if not k.startswith("time/")} for r in rows]  # noqa: E731
    rows = strip(_rows(full / "progress.csv"))
    assert strip(_rows(part / "progress.csv")) == rows
    assert [float(r["disc/replay_pairs"]) for r in rows[1:]] == [128, 256, 384, 384, 384, 384]
    assert all(math.isfinite(float(r["disc/grad_penalty"])) or float(r["disc/skipped"]) == 1 for r in rows[1:])
    skipped = {float(r["disc/skipped"]) for r in rows[1:]}
    assert skipped == {0.0, 1.0}, skipped  # the gate both skipped and let D step in this run


@pytest.mark.slow
def test_the_loop_learns_with_the_true_reward_as_its_only_term(tmp_path) -> None:
    """The check users of GAIL libraries are told to make first: replace D's reward by the
    env's true reward; the same rollout / GAE / TRPO / critic machinery must then learn."""
    from mixgail.data.collect import collect

    expert = collect("mixgail/RCCar-v0", "scripted", 600, "expert", seed=0, num_envs=2)
    config = _config("gail", env="mixgail/RCCar-v0", reward_form="env", steps=32 * 16 * 64, num_envs=16,
                     rollout_steps=64, eval_every=32 * 16 * 64, eval_episodes=4, critic_epochs=5)
    trainer = AdversarialTrainer(config, expert, None)
    before = trainer._evaluate()["scaled_performance"]
    after = trainer.train()["scaled_performance"]
    assert before < 0.5 and after > 0.9, (before, after)


def test_python_api_reads_like_the_paper(pendulum_expert, pendulum_negative) -> None:
    import mixgail

    run = mixgail.MixGAIL("Pendulum-v1", pendulum_expert, pendulum_negative, num_envs=2, rollout_steps=32,
                          eval_every=64, eval_episodes=1, eta_schedule="exponential", eta_decay=0.5)
    result = run.train(128)
    assert run.trainer.env_steps == 128 and run.trainer.eta == 0.25 and "scaled_performance" in result
    assert run.policy.act(pendulum_expert.obs[:3], deterministic=True).shape == (3, 1)
    gail = mixgail.GAIL("Pendulum-v1", pendulum_expert, num_envs=2, rollout_steps=32, eval_every=64, eval_episodes=1)
    assert gail.config.algo == "gail" and gail.trainer.cor is None


def test_cor_offset_shifts_the_cor_reward_term_only(tmp_path, pendulum_expert, pendulum_negative) -> None:
    class Batch:  # what add_rewards needs of a RolloutBatch
        def __init__(self) -> None:
            self.terms: dict[str, np.ndarray] = {}

        def add_reward(self, name: str, values: np.ndarray) -> None:
            self.terms[name] = values

    import torch

    obs = torch.as_tensor(pendulum_expert.obs[:64], dtype=torch.float32)
    actions = torch.as_tensor(pendulum_expert.actions[:64], dtype=torch.float32)
    terms = []
    for offset in (0.0, 0.5):
        trainer = AdversarialTrainer(_config("mixgail", cor_offset=offset), pendulum_expert, pendulum_negative,
                                     tmp_path / str(offset))
        batch = Batch()
        stats = trainer.add_rewards(batch, obs, actions)
        terms.append((batch.terms, stats["reward/cor_mean"]))
    (plain, cor_mean), (shifted, cor_mean_shifted) = terms
    np.testing.assert_array_equal(shifted["gail"], plain["gail"])
    np.testing.assert_allclose(shifted["cor"], plain["cor"] - 0.5, atol=1e-7)
    assert cor_mean == cor_mean_shifted == pytest.approx(float(plain["cor"].mean()))  # CoR itself is logged
    with pytest.raises(MixgailError, match="cor-offset"):
        _config("mixgail", cor_offset=float("nan"))


def test_cor_absorbing_takes_the_absorbing_cor_from_the_datasets(tmp_path, pendulum_expert, pendulum_negative) -> None:
    from mixgail.rewards.cor_term import CorTerm

    # Negatives whose episodes end in a failure (terminated), an expert that never terminates.
    crashes = dataclasses.replace(pendulum_negative, terminated=pendulum_negative.truncated.copy(),
                                  truncated=np.zeros_like(pendulum_negative.truncated))
    for flag, expected in ((True, 0.0), (False, None)):
        trainer = AdversarialTrainer(_config("mixgail", cor_absorbing=flag), pendulum_expert, crashes,
                                     tmp_path / str(flag))
        (cor,) = [term for term in trainer.terms if isinstance(term, CorTerm)]
        assert cor.absorbing == expected and cor.gamma == trainer.config.gamma


def test_every_seed_and_method_is_evaluated_on_the_same_episodes(tmp_path, pendulum_expert, pendulum_negative) -> None:
    from mixgail.trainers.rl import train_expert
    from mixgail.trainers.rl_config import ExpertConfig

    seen = []
    for algo, seed in (("gail", 0), ("mixgail", 7), ("mixgail-gradient", 11)):
        out = tmp_path / f"{algo}-{seed}"
        negative = None if algo == "gail" else pendulum_negative
        AdversarialTrainer(_config(algo, seed=seed, steps=256), pendulum_expert, negative, out).train()
        seen.append(json.loads((out / "config.json").read_text())["eval_seeds"])
    # `mixgail expert` evaluates on the same protocol.
    expert = ExpertConfig.for_env("Pendulum-v1", steps=256, num_envs=2, rollout_steps=128, eval_every=0,
                                  eval_episodes=2, checkpoint_every=0, seed=5, hidden=(8,))
    train_expert(expert, tmp_path / "expert")
    seen.append(json.loads((tmp_path / "expert" / "config.json").read_text())["eval_seeds"])
    assert all(s == list(eval_protocol("Pendulum-v1", 2).seeds) for s in seen), seen


class _ScriptedCritic(torch.nn.Module):
    """A stand-in for the trainer's MultiHeadCritic: every state's value on head ``name`` is
    ``script[trainer.iteration][name]``, so the values at the initial states s0 (and with them
    dV_D and dV_C of eqs. 12-13) are set by the test. The real critic is kept underneath, times
    zero, so that the loop's critic fit still has a graph to step through."""

    def __init__(self, real: torch.nn.Module, trainer: AdversarialTrainer, script: list[dict[str, float]]):
        super().__init__()
        self.real, self.trainer, self.script = real, trainer, script

    @property
    def heads(self) -> list[str]:
        return self.real.heads

    def forward(self, obs_norm: torch.Tensor) -> dict[str, torch.Tensor]:
        level = self.script[self.trainer.iteration]
        return {name: 0.0 * v + level[name] for name, v in self.real(obs_norm).items()}

    def value(self, name: str, obs_norm: torch.Tensor) -> torch.Tensor:
        return self.forward(obs_norm)[name]


# V_D(s0), V_C(s0) after each iteration's critic fit (index: iteration, 1-based), and the eta
# the conditional rule must leave after it (eta0 1, decay 0.5; eta <- 0.5 eta iff dV_D > dV_C):
#   1: no earlier values yet               -> 1     (and no deltas logged)
#   2: dV_D = 1.0 - 0.0 = 1.0 > dV_C = 0.5  -> 0.5
#   3: dV_D = 0.2 < dV_C = 0.5              -> 0.5
#   4: dV_D = 0.0 = dV_C = 0.0 (not greater) -> 0.5
#   5: dV_D = 1.8 > dV_C = -0.5             -> 0.25
#   6: dV_D = -1.0 > dV_C = -2.0            -> 0.125 (both fell; V_C fell more)
_SCRIPT = [
    {"gail": 0.0, "cor": 0.0},  # index 0: before the first iteration (not read)
    {"gail": 0.0, "cor": 0.0},
    {"gail": 1.0, "cor": 0.5},
    {"gail": 1.2, "cor": 1.0},
    {"gail": 1.2, "cor": 1.0},
    {"gail": 3.0, "cor": 0.5},
    {"gail": 2.0, "cor": -1.5},
]
_EXPECTED_ETA = [1.0, 0.5, 0.5, 0.5, 0.25, 0.125]
_EXPECTED_DELTAS = [None, (1.0, 0.5), (0.2, 0.5), (0.0, 0.0), (1.8, -0.5), (-1.0, -2.0)]


def test_conditional_eta_decays_in_the_loop_exactly_when_v_gail_gains_more(pendulum_expert, pendulum_negative) -> None:
    """MixGAIL's conditional rule as the training loop applies it (Algorithm 1 line 5): after
    each policy step and critic fit, the values at the fixed initial states are compared with
    the previous iteration's, and eta decays only where dV_D > dV_C."""
    config = _config("mixgail", eta0=1.0, eta_schedule="conditional", eta_decay=0.5, steps=6 * 2 * 16,
                     num_envs=2, rollout_steps=16, critic_epochs=1, eval_every=10**9)
    trainer = AdversarialTrainer(config, pendulum_expert, pendulum_negative)
    trainer.critic = _ScriptedCritic(trainer.critic, trainer, _SCRIPT)
    for expected_eta, expected_deltas in zip(_EXPECTED_ETA, _EXPECTED_DELTAS):
        eta_used = trainer.eta
        stats = trainer.iterate()
        assert stats["eta"] == eta_used  # the iteration's rewards were weighted with the old eta
        assert trainer.eta == expected_eta, (trainer.iteration, trainer.eta)
        assert trainer.term_weights == {"gail": 1.0, "cor": expected_eta}
        if expected_deltas is None:
            assert "eta/delta_v_gail" not in stats and "eta/delta_v_cor" not in stats
        else:
            assert (stats["eta/delta_v_gail"], stats["eta/delta_v_cor"]) == pytest.approx(expected_deltas)


def test_conditional_eta_stays_put_without_the_cor_term(pendulum_expert, pendulum_negative) -> None:
    """GAIL has no CoR term: eta is 0 and the conditional rule never runs (its default schedule is
    conditional; another decay would be another method's setting, refused)."""
    trainer = AdversarialTrainer(_config("gail", eta_schedule="conditional", steps=2 * 2 * 16,
                                         num_envs=2, rollout_steps=16, eval_every=10**9), pendulum_expert, None)
    for _ in range(2):
        stats = trainer.iterate()
        assert trainer.eta == 0.0 and "eta/delta_v_gail" not in stats
