from mixgail.cli import main
from mixgail.logging import read_progress

SMALL = ["--env", "Pendulum-v1", "--steps", "512", "--num-envs", "2", "--rollout-steps", "128",
         "--eval-episodes", "1", "--checkpoint-every", "256"]


def test_expert_writes_a_run(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["expert", *SMALL, "--algo", "trpo", "--seed", "1", "--out", str(out)]) == 0
    assert "policy.pt" in capsys.readouterr().out
    for name in ("config.json", "progress.csv", "policy.pt", "state.pt", "tb",
                 "checkpoints/policy_256.pt"):
        assert (out / name).exists(), name
    assert read_progress(out / "progress.csv")[-1]["env_steps"] == "512"


def test_bad_input_is_one_line_and_overwrites_nothing(tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    (out / "keep.txt").write_text("precious")
    assert main(["expert", *SMALL, "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert err.startswith("error:") and "--force" in err and len(err.strip().splitlines()) == 1
    assert (out / "keep.txt").read_text() == "precious"
    # --force never deletes a directory that is not a run
    assert main(["expert", *SMALL, "--out", str(out), "--force"]) == 1
    assert (out / "keep.txt").exists()

    fresh = tmp_path / "fresh"
    assert main(["expert", "--env", "Pendulum-v1", "--steps", "0", "--out", str(fresh)]) == 1
    assert "--steps must be > 0" in capsys.readouterr().err
    assert main(["expert", "--env", "NoSuch-v0", "--steps", "10", "--out", str(fresh)]) == 1
    assert "unknown env" in capsys.readouterr().err
    assert main(["expert", *SMALL, "--algo", "sac", "--out", str(fresh)]) == 1
    assert "unknown --optimizer" in capsys.readouterr().err
    assert main(["expert", *SMALL, "--gamma", "1.5", "--out", str(fresh)]) == 1
    assert "gamma" in capsys.readouterr().err
    assert not fresh.exists()


def test_force_replaces_a_previous_run(tmp_path):
    out = tmp_path / "run"
    assert main(["expert", *SMALL, "--out", str(out)]) == 0
    assert main(["expert", *SMALL, "--out", str(out)]) == 1
    assert main(["expert", *SMALL, "--out", str(out), "--force", "--seed", "5"]) == 0
    assert '"seed": 5' in (out / "config.json").read_text()


def test_gamma_overrides_the_env_preset(tmp_path):
    import json

    out = tmp_path / "run"
    assert main(["expert", *SMALL, "--gamma", "0.97", "--out", str(out)]) == 0
    assert json.loads((out / "config.json").read_text())["gamma"] == 0.97  # Pendulum's preset: 0.9
