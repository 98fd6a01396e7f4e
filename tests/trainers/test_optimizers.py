"""The adversarial loop with each policy optimiser: PPO resumes exactly, config.json records
the optimiser and only its own settings, and settings that do not fit are refused."""

from __future__ import annotations

import csv
import dataclasses
import json
from pathlib import Path

import pytest

from mixgail.errors import MixgailError
from mixgail.trainers.adversarial import AdversarialTrainer
from mixgail.trainers.config import AdversarialConfig
from mixgail.trainers.optimizers import OPTIMIZERS


def _config(algo: str, **kw) -> AdversarialConfig:
    base = dict(
        algo=algo, env="Pendulum-v1", steps=4 * 4 * 64, seed=3, num_envs=4, rollout_steps=64,
        eval_every=512, eval_episodes=2, checkpoint_every=2, critic_epochs=2, disc_minibatch=128,
        eta_decay=0.9, optimizer="ppo", ppo_epochs=3, ppo_minibatch=64,
    )
    base.update(kw)
    return AdversarialConfig(**base)


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return [{k: v for k, v in r.items() if not k.startswith("time/")} for r in csv.DictReader(f)]


def test_ppo_resume_equals_uninterrupted(tmp_path, pendulum_expert, pendulum_negative) -> None:
    """The Adam moments and the minibatch generator are in the checkpoint: a killed and resumed
    PPO run logs exactly what the uninterrupted one does."""
    full = tmp_path / "full"
    AdversarialTrainer(_config("mixgail"), pendulum_expert, pendulum_negative, full).train()
    part = tmp_path / "part"
    AdversarialTrainer(_config("mixgail", steps=2 * 256), pendulum_expert, pendulum_negative, part).train()
    resumed = AdversarialTrainer(_config("mixgail"), pendulum_expert, pendulum_negative, part)
    resumed.resume()
    resumed.train()
    rows = _rows(full / "progress.csv")
    assert _rows(part / "progress.csv") == rows
    assert {"policy/clip_frac", "policy/kl", "policy/epochs"} <= set(rows[0])
    # PPO moved the policy: its KL is positive after the first iteration.
    assert all(float(r["policy/kl"]) > 0 for r in rows[1:])
    config = json.loads((full / "config.json").read_text())
    assert config["optimizer"] == "ppo" and config["ppo_epochs"] == 3
    assert not {"max_kl", "damping", "fisher_fraction"} & set(config)


def test_each_run_records_only_its_optimizer_settings() -> None:
    trpo = AdversarialConfig(algo="gail").run_dict()
    assert trpo["optimizer"] == "trpo" and "max_kl" in trpo
    assert not [k for k in trpo if k.startswith("ppo_")]
    ppo = AdversarialConfig(algo="gail", optimizer="ppo", ppo_lr=1e-3).run_dict()
    assert ppo["ppo_lr"] == 1e-3 and "max_kl" not in ppo and "entropy_coef" in ppo  # shared


def test_the_registry_names_config_fields() -> None:
    fields = {f.name for f in dataclasses.fields(AdversarialConfig)}
    owned = [name for entry in OPTIMIZERS.values() for name in entry.fields]
    assert set(owned) <= fields and len(owned) == len(set(owned))  # each field has one owner
    assert AdversarialConfig().optimizer == "trpo"  # the paper's stays the default


@pytest.mark.parametrize(
    "kw, message",
    [
        ({"optimizer": "adam"}, "unknown --optimizer 'adam'; known: trpo, ppo"),
        ({"optimizer": 1}, "unknown --optimizer 1"),
        ({"ppo_lr": 1e-3}, "--ppo-lr does not apply to --optimizer trpo, which reads --trpo-max-kl, --trpo-damping, --trpo-fisher-fraction; it is a setting of --optimizer ppo"),
        ({"optimizer": "ppo", "max_kl": 0.02}, "--trpo-max-kl does not apply to --optimizer ppo, which reads --ppo-lr"),
        ({"optimizer": "ppo", "fisher_fraction": 0.5}, "--trpo-fisher-fraction does not apply to --optimizer ppo"),
        ({"optimizer": "ppo", "ppo_lr": "fast"}, "--ppo-lr must be a finite number, got 'fast'"),
        ({"optimizer": "ppo", "ppo_lr": 0.0}, "--ppo-lr must be > 0"),
        ({"optimizer": "ppo", "ppo_epochs": 2.5}, "--ppo-epochs must be a finite integer, got 2.5"),
        ({"optimizer": "ppo", "ppo_minibatch": True}, "--ppo-minibatch-size must be a finite integer"),
        ({"optimizer": "ppo", "ppo_target_kl": -0.1}, "--ppo-target-kl must be >= 0"),
        ({"optimizer": "ppo", "ppo_clip": float("nan")}, "--ppo-clip-range must be a finite number"),
        ({"max_kl": "big"}, "--trpo-max-kl must be a finite number, got 'big'"),
        ({"damping": -1.0}, "--trpo-damping must be >= 0"),
        ({"fisher_fraction": 1.5}, "--trpo-fisher-fraction must be in (0, 1]"),
    ],
)
def test_settings_that_do_not_fit_are_one_line_errors(kw, message) -> None:
    with pytest.raises(MixgailError, match="^" + message.replace("(", r"\(").replace(")", r"\)").replace(".", r"\.")):
        AdversarialConfig(algo="gail", **kw)


def test_from_dict_of_an_older_run_is_trpo() -> None:
    """A config saved before the optimiser existed (no optimizer key) reads as TRPO."""
    old = {k: v for k, v in AdversarialConfig().to_dict().items() if k != "optimizer" and not k.startswith("ppo_")}
    assert AdversarialConfig.from_dict(old).optimizer == "trpo"
