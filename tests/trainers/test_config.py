"""The configs are declared once (issue 16 item 5): frozen, every field with a docstring,
derived values as properties, one validate() whose messages name the option, and the flat
stored layout that saved runs have."""

from __future__ import annotations

import dataclasses
import json
import re

import pytest

from mixgail.algos.configs import PPOConfig, TRPOConfig
from mixgail.config_fields import field_docs, option_name
from mixgail.errors import MixgailError
from mixgail.trainers.bc_config import BCConfig
from mixgail.trainers.config import AdversarialConfig
from mixgail.trainers.rl_config import ExpertConfig

CONFIGS = (AdversarialConfig, BCConfig, ExpertConfig, PPOConfig, TRPOConfig)


@pytest.mark.parametrize("cls", CONFIGS)
def test_every_field_has_a_docstring(cls: type) -> None:
    docs = field_docs(cls)
    assert [f.name for f in dataclasses.fields(cls) if not docs.get(f.name)] == []


@pytest.mark.parametrize("cls", CONFIGS)
def test_configs_are_frozen(cls: type) -> None:
    config = cls()
    name = dataclasses.fields(cls)[0].name
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(config, name, getattr(config, name))


def test_replace_makes_a_checked_copy() -> None:
    config = AdversarialConfig(algo="gail")
    longer = config.replace(steps=1000)
    assert (config.steps, longer.steps) == (500_000, 1000) and longer == dataclasses.replace(config, steps=1000)
    with pytest.raises(MixgailError, match="^--steps must be > 0, got 0$"):
        config.replace(steps=0)
    with pytest.raises(MixgailError, match="^--batch-size must be >= 1, got 0$"):
        BCConfig().replace(batch_size=0)


def test_normalised_values_as_given() -> None:
    config = AdversarialConfig(algo="mixgail-gradient", policy_hidden=[32, 32])
    assert config.policy_hidden == (32, 32) and config.eta_schedule == "exponential"
    assert BCConfig(policy_hidden=[8]).policy_hidden == (8,)
    assert ExpertConfig(hidden=[16, 16]).hidden == (16, 16)


def test_optimizer_settings_are_views_of_the_flat_fields() -> None:
    config = AdversarialConfig(max_kl=0.02, damping=0.2, fisher_fraction=0.5, entropy_coef=0.01)
    assert config.trpo == dataclasses.replace(TRPOConfig(), max_kl=0.02, damping=0.2, fisher_fraction=0.5,
                                              entropy_coef=0.01)  # fmt: skip
    ppo = AdversarialConfig(optimizer="ppo", ppo_clip=0.1, ppo_epochs=3, ppo_minibatch=64, ppo_target_kl=0.0)
    assert (ppo.ppo.clip_range, ppo.ppo.epochs, ppo.ppo.minibatch_size, ppo.ppo.target_kl) == (0.1, 3, 64, None)
    assert config.iteration_steps == config.num_envs * config.rollout_steps
    assert "trpo" not in config.to_dict() and "ppo" not in config.to_dict()  # the stored layout stays flat


def test_option_names_come_from_the_fields() -> None:
    assert option_name(AdversarialConfig, "torch_threads") == "--threads"
    assert option_name(AdversarialConfig, "rollout_backend") == "--backend"
    assert option_name(AdversarialConfig, "num_envs") == "--num-envs"
    assert option_name(BCConfig, "torch_threads") == option_name(ExpertConfig, "torch_threads") == "--threads"


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        ({"num_envs": 0}, "--num-envs must be >= 1, got 0"),
        ({"torch_threads": 0}, "--threads must be >= 1, got 0"),
        ({"rollout_backend": "mpi", "rollout_workers": 1}, "unknown --backend 'mpi'; known: local, ray"),
        ({"eta0": -1.0}, "--eta0 must be >= 0, got -1.0"),
        ({"eta_decay": 1.5}, "--eta-decay must be in (0, 1], got 1.5"),
        ({"alpha": 0.0}, "--alpha must be > 0, got 0.0"),
        ({"lam": 1.5}, "--lam must be in [0, 1], got 1.5"),
        ({"disc_lr": 0.0}, "--disc-lr must be > 0, got 0.0"),
        ({"critic_hidden": (64, 0)}, "--critic-hidden must be layer widths"),
        ({"reward_form": "x"}, "unknown --reward-form 'x'"),
        ({"env_kwargs": [1]}, "--env-kwargs must be a mapping"),
        ({"algo": "gail", "eta_schedule": "bogus"}, "unknown eta schedule 'bogus'"),
        # The discriminator's stabilisers (docs/discriminator.md).
        ({"disc_grad_penalty": -0.5}, "--disc-grad-penalty must be >= 0, got -0.5"),
        ({"disc_grad_penalty_target": "wgan"}, "unknown --disc-grad-penalty-target 'wgan'; known: r1, wgan-gp"),
        ({"disc_replay": 0}, "--disc-replay must be >= 1, got 0"),
        ({"disc_replay": 2.5}, "--disc-replay must be a finite integer, got 2.5"),
        ({"disc_max_accuracy": 0.5}, "--disc-max-accuracy must be in (0.5, 1], got 0.5"),
        ({"disc_max_accuracy": 1.5}, "--disc-max-accuracy must be in (0.5, 1], got 1.5"),
        ({"disc_spectral_norm": "yes"}, "--disc-spectral-norm must be true or false, got 'yes'"),
    ],
)
def test_validation_is_one_line_and_names_the_option(kw: dict, message: str) -> None:
    with pytest.raises(MixgailError, match="^" + message.replace("(", r"\(").replace(")", r"\)").replace("[", r"\[")):
        AdversarialConfig(**kw)


def test_expert_config_checks_its_nested_settings() -> None:
    ExpertConfig(ppo=PPOConfig(target_kl=None, value_clip=None)).validate()  # None: never / no clipping
    with pytest.raises(MixgailError, match="^--ppo-epochs must be >= 1"):
        ExpertConfig(ppo=PPOConfig(epochs=0)).validate()
    with pytest.raises(MixgailError, match=r"^--trpo-backtrack-coef must be in \(0, 1\]"):
        ExpertConfig(trpo=TRPOConfig(backtrack_coef=1.5)).validate()
    with pytest.raises(MixgailError, match="^--num-envs must be >= 1"):
        ExpertConfig(num_envs=0).validate()


def test_a_flat_saved_config_reads_back(tmp_path) -> None:
    """config.json is flat (as every recorded run's is) and reads back to the same config."""
    config = AdversarialConfig(algo="mixgail", max_kl=0.02, policy_hidden=(32, 32), env_kwargs={"a": 1})
    saved = json.loads(json.dumps(config.to_dict()))
    assert all(not isinstance(v, dict) or k == "env_kwargs" for k, v in saved.items())
    assert AdversarialConfig.from_saved(saved) == config
    old = {k: v for k, v in saved.items() if k != "cor_offset"}  # recorded before cor_offset existed
    assert AdversarialConfig.from_saved(old).cor_offset == 0.0


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        ({"algo": "gail", "alpha": 3.0}, "--alpha does not apply to --algo gail, which reads no method settings; "
                                         "it is a setting of --algo mixgail (choose it, or leave --alpha at its "
                                         "default 1.0)"),
        ({"algo": "gail", "eta_schedule": "constant"}, "--eta-schedule does not apply to --algo gail, which reads "
                                                       "no method settings; it is a setting of --algo mixgail | "
                                                       "mixgail-gradient (choose one"),
        ({"algo": "mixgail-gradient", "cor_offset": 0.0}, "--cor-offset does not apply to --algo mixgail-gradient, "
                                                          "which reads --eta0, --eta-schedule, --eta-decay;"),
        ({"algo": "ic-gail", "confidence_steps": 5}, "--confidence-steps does not apply to --algo ic-gail, which "
                                                     "reads --labelled-fraction; it is a setting of --algo 2iwil"),
        ({"algo": "mixgail", "labelled_fraction": 0.5}, "--labelled-fraction does not apply to --algo mixgail, which "
                                                        "reads --eta0, --eta-schedule, --eta-decay, --alpha,"),
    ],
)
def test_a_setting_of_another_method_is_refused_as_one_of_another_optimizer(kw: dict, message: str) -> None:
    """Issue 30 item 2: what the method does not read (its MethodSpec.settings leave it out) is
    refused like another optimiser's setting, naming the method and what it reads; at its default
    it is accepted and left out of config.json."""
    with pytest.raises(MixgailError, match="^" + re.escape(message)):
        AdversarialConfig(**kw)
    assert "alpha" not in AdversarialConfig(algo="gail", alpha=1.0).run_dict()
    # The method's own default eta schedule is a default, not a setting of another method.
    assert AdversarialConfig(algo="gail", eta_schedule="conditional") == AdversarialConfig(algo="gail")


def test_the_sections_are_views_through_the_one_table() -> None:
    from mixgail.trainers.factories import METHODS
    from mixgail.trainers.optimizers import OPTIMIZERS
    from mixgail.trainers.sections import SECTION_KEYS, method_settings

    fields = {f.name for f in dataclasses.fields(AdversarialConfig)}
    assert set(SECTION_KEYS) <= fields
    assert all(set(spec.settings) <= set(method_settings()) for spec in METHODS.values())
    assert [k for entry in OPTIMIZERS.values() for k in entry.fields] == [
        k for k, (section, _) in SECTION_KEYS.items() if section in OPTIMIZERS]
    config = AdversarialConfig(optimizer="ppo", ppo_clip=0.1, alpha=2.0)
    assert config.section("ppo")["clip_range"] == 0.1 == config.ppo.clip_range
    assert config.section("cor") == {"alpha": 2.0, "form": "kernel-ratio", "method": "exact", "offset": 0.5,
                                     "absorbing": False}
    trpo = AdversarialConfig().section("trpo")
    assert {k: getattr(AdversarialConfig().trpo, k) for k in trpo} == trpo  # the typed view agrees


def test_a_saved_config_keeps_only_what_its_method_read() -> None:
    """A checkpoint holds every field, an old one the values of then (cor_offset 0 before 0.5, or a
    setting an experiment's --set gave every column): what the method did not read takes its default."""
    saved = {**AdversarialConfig(algo="gail").to_dict(), "cor_offset": 0.0, "alpha": 3.0, "eta_schedule": "constant"}
    assert AdversarialConfig.from_saved(saved) == AdversarialConfig(algo="gail")
    config_json = AdversarialConfig(algo="gail").run_dict()  # no cor_offset: GAIL's legacy default does not apply
    assert AdversarialConfig.from_saved(config_json) == AdversarialConfig(algo="gail")


def test_paper_settings_pick_the_papers_eta_decay_unless_a_schedule_is_given() -> None:
    from mixgail.trainers.config import PAPER_ETA_SCHEDULE, PAPER_SETTINGS, with_paper_settings

    def option(key, value):
        return f"--{key} {value}"

    assert with_paper_settings({}, option, "mixgail") == {**PAPER_SETTINGS, "eta_schedule": PAPER_ETA_SCHEDULE}
    # MG (const) is one of the paper's columns too: a given schedule is not a contradiction.
    assert with_paper_settings({"eta_schedule": "constant"}, option, "mixgail")["eta_schedule"] == "constant"
    assert "eta_schedule" not in with_paper_settings({}, option, "gail")  # GAIL has no eta
    assert "cor_offset" not in with_paper_settings({}, option, "gail")  # nor CoR: only what it reads
    AdversarialConfig(algo="gail", **with_paper_settings({}, option, "gail"))
    assert AdversarialConfig(algo="mixgail").eta_schedule == "constant"  # the default, with the centred CoR


STABILISER_FIELDS = ("disc_grad_penalty", "disc_grad_penalty_target", "disc_spectral_norm", "disc_replay",
                     "disc_max_accuracy")


def test_the_discriminator_stabilisers_are_off_by_default_and_in_old_configs() -> None:
    """Runs recorded before the stabilisers (config.json without their keys) load with them off,
    and a default config gives the discriminator fit none of them."""
    from mixgail.trainers.factories import make_disc_stabilisers

    assert make_disc_stabilisers(AdversarialConfig()) == {}
    old = {k: v for k, v in AdversarialConfig(algo="gail").to_dict().items() if k not in STABILISER_FIELDS}
    assert AdversarialConfig.from_saved(old) == AdversarialConfig(algo="gail")
    on = AdversarialConfig(disc_grad_penalty=10.0, disc_replay=3, disc_max_accuracy=0.9)
    parts = make_disc_stabilisers(on)
    assert set(parts) == {"penalty", "replay", "gate"}
    assert (parts["penalty"].weight, parts["penalty"].target) == (10.0, "wgan-gp")
    assert parts["replay"].iterations == 3 and parts["gate"].max_accuracy == 0.9


def test_paper_settings_refuse_a_stabiliser_and_switch_them_off() -> None:
    from mixgail.trainers.config import with_paper_settings

    def option(key, value):
        return f"--{key} {value}"

    for key, on in (("disc_grad_penalty", 1.0), ("disc_spectral_norm", True), ("disc_replay", 2),
                    ("disc_max_accuracy", 0.99)):
        with pytest.raises(MixgailError, match=f"^--{key} {on} contradicts --paper"):
            with_paper_settings({key: on}, option, "gail")
    # --paper pins them off even where a default or a preset were to switch one on.
    paper = with_paper_settings({}, option, "gail")
    assert (paper["disc_grad_penalty"], paper["disc_spectral_norm"], paper["disc_replay"],
            paper["disc_max_accuracy"]) == (0.0, False, 1, 1.0)
    assert with_paper_settings({"disc_grad_penalty": 0.0}, option, "gail")["disc_grad_penalty"] == 0.0
