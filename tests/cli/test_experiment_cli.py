"""Bad input to `mixgail experiment` / `mixgail demo`: one line, exit 1, nothing written."""

from __future__ import annotations

from pathlib import Path

import pytest

from mixgail.cli import main


@pytest.mark.parametrize(
    "args, message",
    [
        (["table9"], "unknown preset 'table9'; known presets: table1, table2, table3"),
        (["table1", "--env", "NoSuchEnv-v0"], "unknown env 'NoSuchEnv-v0'"),
        (["table1", "--seeds", "0"], "--seeds must be > 0"),
        (["table1", "--seeds", "-2"], "--seeds must be > 0"),
        (["table1", "--backend", "slurm"], "unknown backend 'slurm'"),
        (["table1", "--steps", "-5"], "--steps must be > 0"),
        (["table1", "--pairs", "1"], "--pairs must be >= 2"),
        (["table1", "--set", "max_kl"], "--set takes KEY=VALUE, got 'max_kl'"),
        (["table1", "--set", "maxkl=0.1"], "--set maxkl: unknown setting; known: absorbing, alpha"),
        (["table1", "--set", "max_kl=abc"], "--set max_kl: expected float, got 'abc'"),
        (["table1", "--set", "absorbing=1"], "--set absorbing: expected bool, got 1"),
        (["table1", "--set", "max_kl=-1"], "max-kl must be > 0"),
        (["table1", "--set", "seed=3"], "--set seed: set by --seeds, not by --set"),
        (["table1", "--set", "eta_schedule=constant"], "--set eta_schedule: the preset's methods differ in it"),
        (["table1", "--paper", "--set", "cor_offset=0.5"],
         "--set cor_offset=0.5 contradicts --paper (the paper's cor_offset is 0.0)"),
        # The discriminator's stabilisers (issue 29; docs/discriminator.md).
        (["table1", "--set", "disc_grad_penalty=-1"], "--disc-grad-penalty must be >= 0"),
        (["table1", "--set", "disc_replay=0"], "--disc-replay must be >= 1, got 0"),
        (["table1", "--set", "disc_max_accuracy=0.4"], "--disc-max-accuracy must be in (0.5, 1]"),
        (["table1", "--set", "disc_grad_penalty_target=l2"], "unknown --disc-grad-penalty-target 'l2'"),
        (["table1", "--paper", "--set", "disc_grad_penalty=10"],
         "--set disc_grad_penalty=10.0 contradicts --paper (the paper's disc_grad_penalty is 0.0)"),
    ],
)
def test_bad_experiment_input(args, message, tmp_path, capsys) -> None:
    out = tmp_path / "exp"
    assert main(["experiment", *args, "--out", str(out)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and message in err[0]
    assert not out.exists()


def test_pairs_and_settings_reach_every_run() -> None:
    from mixgail.experiments.settings import parse_settings
    from mixgail.experiments.presets import make_preset
    from mixgail.experiments.runner import make_specs

    preset = make_preset("table1", "mixgail/Torcs-v0", 4_000_000, pairs=48_798)
    assert [(m.expert_pairs, m.negative_pairs) for m in preset.methods] == [(48_798, 0)] + [(24_588, 24_339)] * 3
    table2 = make_preset("table2", "mixgail/Torcs-v0", pairs=48_798)
    assert {m.expert_pairs + m.negative_pairs for m in table2.methods[1:]} == {48_927}
    overrides = parse_settings(["cor_method=knn", "max_kl=0.02", "policy_hidden=[32, 32]"], preset)
    assert overrides == {"cor_method": "knn", "max_kl": 0.02, "policy_hidden": (32, 32)}
    data = {(label, n): f"data/{label}_{n}" for m in preset.methods
            for label, n in (("expert", m.expert_pairs), ("negative", m.negative_pairs))}
    specs = make_specs(preset, 2, Path("out"), data, overrides)
    assert len(specs) == 8
    assert all(s.config["max_kl"] == 0.02 for s in specs)
    # A setting a method does not read is not given to its runs (GAIL and gradient-affecting
    # MixGAIL compute no CoR), so their run configs keep the default, what config.json always
    # recorded for them.
    from mixgail.trainers.config import UNUSED_FIELDS

    reads = {s.config["algo"]: "cor_method" not in UNUSED_FIELDS[s.config["algo"]] for s in specs}
    assert reads == {"gail": False, "mixgail": True, "mixgail-gradient": False}
    assert all(s.config["cor_method"] == ("knn" if reads[s.config["algo"]] else "exact") for s in specs)
    assert {s.config["eta_schedule"] for s in specs if s.config["algo"] == "mixgail"} == {"conditional", "constant"}


def test_a_setting_every_reading_method_shares_may_be_set() -> None:
    """Table II's ratios all decay eta (GAIL does not read it): --set eta_schedule=constant
    reruns the same comparison with another schedule, so it is allowed there and refused
    where the methods differ in it (Table I, the matrix)."""
    from mixgail.experiments.settings import parse_settings
    from mixgail.errors import MixgailError
    from mixgail.experiments.presets import make_preset
    from mixgail.experiments.runner import make_specs

    table2 = make_preset("table2", "mixgail/Torcs-v0", pairs=48_798)
    overrides = parse_settings(["eta_schedule=constant"], table2)
    data = {(label, n): f"data/{label}_{n}" for m in table2.methods
            for label, n in (("expert", m.expert_pairs), ("negative", m.negative_pairs))}
    specs = make_specs(table2, 1, Path("out"), data, overrides)
    assert {s.config["eta_schedule"] for s in specs if s.config["algo"] == "mixgail"} == {"constant"}
    for name in ("table1", "matrix"):
        with pytest.raises(MixgailError, match="the preset's methods differ in it"):
            parse_settings(["eta_schedule=constant"], make_preset(name, "mixgail/Torcs-v0"))


def test_stabiliser_settings_reach_every_run() -> None:
    from mixgail.experiments.settings import parse_settings
    from mixgail.experiments.presets import make_preset
    from mixgail.experiments.runner import make_specs

    preset = make_preset("table1", "mixgail/RCCar-v0", 10_000)
    overrides = parse_settings(["disc_grad_penalty=10", "disc_grad_penalty_target=r1", "disc_spectral_norm=true",
                                "disc_replay=4", "disc_max_accuracy=0.9"], preset)
    data = {(label, n): f"data/{label}_{n}" for m in preset.methods
            for label, n in (("expert", m.expert_pairs), ("negative", m.negative_pairs))}
    specs = make_specs(preset, 1, Path("out"), data, overrides)
    assert all((s.config["disc_grad_penalty"], s.config["disc_grad_penalty_target"], s.config["disc_spectral_norm"],
                s.config["disc_replay"], s.config["disc_max_accuracy"]) == (10.0, "r1", True, 4, 0.9) for s in specs)


def test_env_kwargs_reach_the_preset_and_bad_ones_are_refused(tmp_path, capsys) -> None:
    from mixgail.cli import main
    from mixgail.cli.experiments import env_kwargs_of
    from mixgail.errors import MixgailError

    envs = ["mixgail/RCCar-v0", "mixgail/Racing-v0"]
    assert env_kwargs_of(envs, ["mixgail/RCCar-v0:lidar_noise=0.05", "Racing-v0:track=oval"]) == {
        "mixgail/RCCar-v0": {"lidar_noise": 0.05}, "mixgail/Racing-v0": {"track": "oval"}}
    assert env_kwargs_of(envs[:1], ["lidar_noise=0.05,steer_noise=0.1"]) == {
        "mixgail/RCCar-v0": {"lidar_noise": 0.05, "steer_noise": 0.1}}
    for items, message in ((["lidar_noise=0.05"], "name its env"),
                           (["Pendulum-v1:g=9"], "is not one of the --env"),
                           (["RCCar-v0:lidar_noise=0.1", "RCCar-v0:steer_noise=0.1"], "given twice"),
                           (["RCCar-v0:notakey"], "expected KEY=VALUE")):
        with pytest.raises(MixgailError, match=message):
            env_kwargs_of(envs, items)
    out = tmp_path / "x"
    assert main(["experiment", "table1", "--env", "RCCar-v0", "--out", str(out), "--env-kwargs", "bogus=1"]) == 1
    assert "bogus" in capsys.readouterr().err and not out.exists()


def test_the_demo_stage_is_the_demos_own(tmp_path, capsys) -> None:
    from mixgail.cli import main

    out = tmp_path / "x"
    assert main(["experiment", "matrix", "--stage", "demo", "--out", str(out)]) == 1
    assert "--stage must be one of dev, test, got 'demo'" in capsys.readouterr().err and not out.exists()


def test_a_setting_no_column_reads_is_refused(tmp_path, capsys) -> None:
    """Each column gets only the settings its method reads, so a --set no column reads would be
    dropped without effect: it is refused instead, before anything is written."""
    for args in (["experiment", "matrix", "--methods", "GAIL", "--set", "alpha=2"],
                 ["tune", "matrix", "--methods", "GAIL", "--grid", "cor_offset=0,0.5"]):
        assert main([*args, "--out", str(tmp_path / "x")]) == 1
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "no method of the preset reads it (GAIL), so it would change nothing" in err[0], err
        assert not (tmp_path / "x").exists()
