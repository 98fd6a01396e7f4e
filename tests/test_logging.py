import csv
import json
import math

from mixgail.logging import RunLogger, read_progress, write_config


def test_progress_rows_flush_and_new_columns_extend_the_table(tmp_path):
    logger = RunLogger(tmp_path, tensorboard=False)
    logger.log({"env_steps": 10, "policy/kl": 0.5}, step=10)
    # each row is on disk as soon as it is logged
    assert read_progress(tmp_path / "progress.csv") == [{"env_steps": "10", "policy/kl": "0.5"}]
    logger.log({"env_steps": 20, "policy/kl": math.nan, "rollout/ep_progress": 0.25}, step=20)
    logger.log({"env_steps": 30}, step=30)
    logger.close()
    with open(tmp_path / "progress.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["env_steps", "policy/kl", "rollout/ep_progress"]
    assert rows[1] == ["10", "0.5", ""] and rows[2] == ["20", "nan", "0.25"] and rows[3] == ["30", "", ""]


def test_append_resumes_an_existing_file(tmp_path):
    with RunLogger(tmp_path, tensorboard=False) as logger:
        logger.log({"a": 1, "b": 2.0}, step=1)
    with RunLogger(tmp_path, tensorboard=False, append=True) as logger:
        logger.log({"a": 2, "b": 3.0}, step=2)
    assert [r["a"] for r in read_progress(tmp_path / "progress.csv")] == ["1", "2"]


def test_tensorboard_and_config(tmp_path):
    from dataclasses import dataclass

    @dataclass
    class Cfg:
        lr: float = 0.1
        hidden: tuple = (4, 4)

    with RunLogger(tmp_path) as logger:
        logger.write_config(Cfg())
        logger.log({"x": 1.0}, step=0)
    assert json.loads((tmp_path / "config.json").read_text()) == {"lr": 0.1, "hidden": [4, 4]}
    assert any((tmp_path / "tb").iterdir())
    write_config(tmp_path / "c2.json", {"inf": math.inf})
    assert json.loads((tmp_path / "c2.json").read_text()) == {"inf": "inf"}
