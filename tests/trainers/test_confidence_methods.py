"""2IWIL and IC-GAIL end to end on a Pendulum-v1 pool (small budgets): their files and parts,
bit-exact resume, the Python API, and the one-line errors of bad input."""

from __future__ import annotations

import csv
import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from mixgail.checkpoint import load_checkpoint
from mixgail.data.pool import mix_demonstrations
from mixgail.errors import MixgailError
from mixgail.trainers.adversarial import AdversarialTrainer
from mixgail.trainers.config import AdversarialConfig
from mixgail.trainers.factories import method_spec

METHODS = ("2iwil", "ic-gail")


@pytest.fixture(scope="module")
def pool(pendulum_expert, pendulum_negative):
    """8 swing-up episodes and 4 random-torque ones, confidence 1 / 0 per pair."""
    return mix_demonstrations([pendulum_expert, pendulum_negative], seed=0, confidence="labels")


def _config(algo: str, **kw) -> AdversarialConfig:
    base = dict(algo=algo, env="Pendulum-v1", steps=4 * 4 * 32, seed=3, num_envs=4, rollout_steps=32,
                eval_every=256, eval_episodes=2, checkpoint_every=2, critic_epochs=2, disc_minibatch=64,
                disc_epochs=2)
    own = {"labelled_fraction": 0.5, "confidence_steps": 200}  # where the method reads them (else refused)
    base.update({key: value for key, value in own.items() if key in method_spec(algo).settings}, **kw)
    return AdversarialConfig(**base)


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return [{k: v for k, v in r.items() if not k.startswith("time/")} for r in csv.DictReader(f)]


@pytest.mark.parametrize("algo", METHODS)
def test_a_run_writes_its_settings_progress_and_the_pools_scale(algo, tmp_path, pool) -> None:
    out = tmp_path / algo
    trainer = AdversarialTrainer(_config(algo), unlabelled=pool, out_dir=out)
    trainer.train()
    config = json.loads((out / "config.json").read_text())
    assert config["algo"] == algo and config["labelled_fraction"] == 0.5
    assert not {"expert", "negative", "eta0", "alpha"} & set(config)  # fields the method does not read
    assert ("confidence_steps" in config) == (algo == "2iwil")
    assert config["score_reference"] == pool.score_reference.restricted(trainer.protocol.seeds).to_dict()
    rows = _rows(out / "progress.csv")
    assert [float(r["env_steps"]) for r in rows] == [0, 128, 256, 384, 512]
    labelled = int(float(rows[0]["confidence/labelled_pairs"]))
    assert labelled % 200 == 0 and 0 < labelled < pool.num_pairs  # whole 200-step episodes
    prior = float(rows[0]["confidence/prior"])
    assert 0 < prior < 1
    assert (out / "policy.pt").exists()
    state = load_checkpoint(out / "checkpoint.pt", kind="adversarial-run")
    if algo == "2iwil":  # the predicted confidences are the run's state; r / alpha averages 1
        weights = state["demo_weights"]["weights"]
        assert weights.shape == (pool.num_pairs,) and float(weights.mean()) == pytest.approx(1.0, rel=1e-5)
        assert 0 <= float(rows[0]["confidence/hidden_mae"]) <= 1
    else:  # alpha from the labelled fraction: the share of swing-up pairs among them
        assert "demo_weights" not in state
        assert trainer.disc_fit.negative is not None and len(trainer.disc_fit.negative.obs) == labelled
        assert prior == pytest.approx(float(trainer.disc_fit.negative.weights.mean()), rel=1e-6)


@pytest.mark.parametrize("algo", METHODS)
def test_resume_equals_uninterrupted(algo, tmp_path, pool) -> None:
    """A run stopped after its checkpoint and resumed logs what an unstopped one does; 2IWIL's
    resumed run reads its confidences from the checkpoint (the classifier does not run again)."""
    full, part = tmp_path / "full", tmp_path / "part"
    AdversarialTrainer(_config(algo), unlabelled=pool, out_dir=full).train()
    AdversarialTrainer(_config(algo, steps=2 * 128), unlabelled=pool, out_dir=part).train()
    resumed = AdversarialTrainer(_config(algo), unlabelled=pool, out_dir=part)
    if resumed.demos.stage is not None:
        resumed.demos.stage.fit = None  # type: ignore[method-assign]  # running it again would fail
    resumed.resume()
    resumed.train()
    assert _rows(part / "progress.csv") == _rows(full / "progress.csv")
    a = load_checkpoint(full / "checkpoint.pt", kind="adversarial-run")
    b = load_checkpoint(part / "checkpoint.pt", kind="adversarial-run")
    assert all(torch.equal(a["disc"][k], b["disc"][k]) for k in a["disc"])


def test_the_python_api_saves_and_loads_a_2iwil_run(tmp_path, pool) -> None:
    from mixgail.trainers.methods import ICGAIL, TwoIWIL

    settings = {k: v for k, v in _config("2iwil").to_dict().items() if k not in ("algo", "env", "expert", "negative", "unlabelled")}
    run = TwoIWIL("Pendulum-v1", pool, **settings).learn(128)
    path = run.save(tmp_path / "iwil.pt")
    again = TwoIWIL.load(path, unlabelled=pool)
    assert torch.equal(again.trainer.disc_fit.expert.weights, run.trainer.disc_fit.expert.weights)
    with pytest.raises(MixgailError, match="pass unlabelled="):
        TwoIWIL.load(path)
    with pytest.raises(MixgailError, match="holds a TwoIWIL model"):
        ICGAIL.load(path, unlabelled=pool)


def test_bad_input_is_one_line_naming_the_method(pool, pendulum_expert, pendulum_negative) -> None:
    cases = [
        (lambda: AdversarialTrainer(_config("2iwil"), negative=pendulum_negative, unlabelled=pool),
         r"2iwil takes the unlabelled dataset, not a negative one \(drop it\)"),
        (lambda: AdversarialTrainer(_config("ic-gail")), r"ic-gail needs an unlabelled dataset \(--unlabelled PATH\)"),
        (lambda: AdversarialTrainer(_config("2iwil"), unlabelled=pendulum_expert),
         "the unlabelled dataset is labelled 'expert', not 'unlabelled'"),
        (lambda: AdversarialTrainer(_config("ic-gail"), unlabelled=dataclasses.replace(pool, confidence=None)),
         "ic-gail needs a per-pair confidence"),
        (lambda: _config("2iwil", labelled_fraction=0.0),
         r"--labelled-fraction must be in \(0, 1\] \(the share of the pool's pairs whose confidence 2iwil sees\), "
         "got 0.0"),
        (lambda: _config("ic-gail", labelled_fraction=1.5), r"--labelled-fraction .* ic-gail sees.*got 1.5"),
        (lambda: _config("2iwil", confidence_steps=0), "--confidence-steps must be >= 1"),
        (lambda: AdversarialTrainer(_config("2iwil"), unlabelled=dataclasses.replace(
            pool, confidence=np.zeros(pool.num_pairs, dtype=np.float32))), "2iwil sees only confidence 0"),
    ]
    for make, message in cases:
        with pytest.raises(MixgailError, match=message) as info:
            make()
        assert "\n" not in str(info.value)
    # A setting GAIL does not read is not range-checked for it: it is another method's, refused as such.
    with pytest.raises(MixgailError, match="^--labelled-fraction does not apply to --algo gail, which reads no "
                                           "method settings; it is a setting of --algo 2iwil | ic-gail"):
        _config("gail", labelled_fraction=7.0)


@pytest.mark.parametrize("algo", ["gail", "mixgail", "mixgail-gradient"])
def test_gail_and_mixgail_draw_their_data_unweighted_as_before(algo, pendulum_expert, pendulum_negative) -> None:
    """The default demonstration sides: the expert set (and eq. 16's negatives) with no weights and
    no stage, so D's loss is called with its four arguments only."""
    negative = None if algo == "gail" else pendulum_negative
    trainer = AdversarialTrainer(_config(algo, steps=128, eval_every=10**6), pendulum_expert, negative)
    demos = trainer.demos
    assert demos.demonstrations is pendulum_expert and demos.weights is None and demos.stage is None
    assert (demos.policy_side is pendulum_negative) == (algo == "mixgail-gradient")
    assert trainer.disc_fit.expert.weights is None
    calls = []
    real = trainer.disc_fit.loss
    trainer.disc_fit.loss = lambda *args, **kw: calls.append(kw) or real(*args, **kw)
    trainer.iterate()
    assert calls and all(kw == {} for kw in calls)


def test_train_adversarial_reads_the_pool_from_its_path_and_resumes(tmp_path, pool) -> None:
    """What `mixgail train --algo ic-gail --unlabelled PATH` calls: the pool read by its role's
    path (labels as stored, the method sees them hidden), and --resume continuing exactly."""
    from mixgail.data.demonstrations import save_demonstrations
    from mixgail.trainers.adversarial import train_adversarial

    path = save_demonstrations(pool, tmp_path / "pool")
    config = _config("ic-gail", unlabelled=str(path))
    train_adversarial(config, tmp_path / "full")
    train_adversarial(config.replace(steps=2 * 128), tmp_path / "part")
    train_adversarial(config, tmp_path / "part", resume=True)
    assert _rows(tmp_path / "part" / "progress.csv") == _rows(tmp_path / "full" / "progress.csv")
    assert json.loads((tmp_path / "full" / "config.json").read_text())["unlabelled"] == str(path)
    with pytest.raises(MixgailError, match=r"ic-gail needs an unlabelled dataset \(--unlabelled PATH\)"):
        train_adversarial(_config("ic-gail"), tmp_path / "none")
