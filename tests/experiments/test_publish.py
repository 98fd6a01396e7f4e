"""`mixgail publish`: slim runs that keep the report's figures, runs stored once and referenced."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import pytest

from mixgail.cli import main
from mixgail.errors import MixgailError
from mixgail.experiments.publish import (
    ANALYSIS_COLUMNS,
    PUBLISHED,
    REPORT_COLUMNS,
    publish,
    round_cell,
    slim_progress,
)
from mixgail.experiments.report import REUSED_RUN, build_report, read_run, write_report

RESULTS = Path(__file__).resolve().parents[2] / "docs" / "results"
REPORT_FILES = ("table.md", "table.csv", "curves.png", "profile.png", "report.json")

# A trainer's progress.csv in miniature: the report's columns, analysis columns, and columns
# nothing published reads, at full float precision (as RunLogger writes them).
HEADER = ["env_steps", "iteration", "eval_return", "scaled_performance", "eta", "disc/policy_acc",
          "time/elapsed", "eval/progress_mean", "eval/offtrack_mean", "rollout/ep_return", "critic/gail/loss"]


def _run(root: Path, label: str, algo: str, seed: int, curve: list[float], jitter: float = 0.0) -> Path:
    d = root / label.lower() / f"seed_{seed}"
    (d / "tb").mkdir(parents=True)
    (d / "tb" / "events.out").write_bytes(b"\0" * 100)
    (d / "checkpoint.pt").write_bytes(b"\0" * 100)
    (d / "config.json").write_text(json.dumps({"label": label, "algo": algo, "seed": seed, "steps": 1000 * (len(curve) - 1),
                                               "eval_seeds": [7, 8]}, indent=2))
    with (d / "progress.csv").open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(HEADER)
        for k, v in enumerate(curve):
            value = v + jitter + 1e-13 * (k + 1)  # digits beyond 7 significant ones: the report must keep them
            writer.writerow([f"{k * 1000.0}", f"{2 * k}.0", repr(value * 123.456789), repr(value), "0.5", "0.87654321987",
                             repr(12.3456789 * (k + 1)), repr(0.1 * k + 1e-12), "0.3", "99.123456789", "0.5"])
            writer.writerow([f"{k * 1000.0 + 500}", f"{2 * k + 1}.0", "nan", "nan", "0.5", "0.91234567891",
                             repr(12.3456789 * (k + 1.5)), "", "", "98.1", "0.4"])
    return d


def _experiment(root: Path, jitter: float = 0.0) -> Path:
    """An experiment directory as `mixgail experiment` leaves it (runs, data, report)."""
    for seed in (0, 1, 2):
        _run(root, "GAIL", "gail", seed, [0.0, 0.3 + 0.1 * seed, 0.6, 0.9 - 0.05 * seed], jitter)
        _run(root, "MixGAIL", "mixgail", seed, [0.0, 0.5 + 0.1 * seed, 0.97, 0.99 - 0.1 * seed], jitter)
    data = root / "data"
    (data / "expert_100").mkdir(parents=True)
    (data / "expert_100" / "metadata.json").write_text('{"total_steps": 100}')
    (data / "expert_100" / "main_data.hdf5").write_bytes(b"\0" * 1000)
    (data / "negative_source.json").write_text('{"steps": 4096}')
    ppo = data / "undertrained_ppo"
    ppo.mkdir()
    (ppo / "config.json").write_text('{"algo": "ppo"}')
    (ppo / "progress.csv").write_text("env_steps,scaled_performance\n0,0.1\n")
    write_report(root, title="fabricated")
    return root


def _report_files(folder: Path) -> dict[str, bytes]:
    return {name: (folder / name).read_bytes() for name in REPORT_FILES}


def test_round_cell_keeps_seven_significant_digits_and_non_numbers() -> None:
    assert round_cell("0.8678369522094727") == "0.867837"
    assert round_cell("4096.0") == "4096" and round_cell("18724.873252128433") == "18724.87"
    assert round_cell("-2.161304548430735e-05") == "-2.161305e-05"
    assert [round_cell(t) for t in ("", "nan", "inf", "-inf", "n/a")] == ["", "nan", "inf", "-inf", "n/a"]
    assert round_cell(round_cell("0.8678369522094727")) == "0.867837"  # publishing twice changes nothing


def test_slim_progress_keeps_the_report_columns_as_written_and_rounds_the_analysis_columns() -> None:
    text = "env_steps,rollout/ep_return,scaled_performance,time/elapsed,eval/progress_mean\r\n" \
           "0.0,1.23456789,0.12345678901234567,1.23456789,0.5000000001\r\n4096.0,2,nan,2.5,\r\n"
    rows = list(csv.reader(slim_progress(text).splitlines()))
    assert rows == [["env_steps", "scaled_performance", "time/elapsed", "eval/progress_mean"],
                    ["0.0", "0.12345678901234567", "1.234568", "0.5000000001"],
                    ["4096.0", "nan", "2.5", ""]]
    assert set(REPORT_COLUMNS).isdisjoint(ANALYSIS_COLUMNS)


def test_slimming_keeps_the_reports_figures(tmp_path: Path) -> None:
    src = _experiment(tmp_path / "exp")
    dest = tmp_path / "pub" / "exp"
    result = publish(src, dest)
    assert result.runs == 6 and result.reused == [] and result.run_bytes < result.source_bytes
    run = dest / "runs" / "gail" / "seed_1"  # the published layout: <folder>/runs/<method>/seed_k
    assert (run / "progress.csv").stat().st_size < 0.7 * (src / "gail" / "seed_1" / "progress.csv").stat().st_size
    assert sorted(p.name for p in run.iterdir()) == ["config.json", "progress.csv"]  # no tb/, no checkpoint
    assert (run / "config.json").read_bytes() == (src / "gail" / "seed_1" / "config.json").read_bytes()
    header = (run / "progress.csv").read_text().splitlines()[0].split(",")
    assert header == ["env_steps", "iteration", "eval_return", "scaled_performance", "disc/policy_acc",
                      "time/elapsed", "eval/progress_mean", "eval/offtrack_mean"]
    assert ",0.8765432," in (run / "progress.csv").read_text()  # 0.87654321987 at 7 significant digits
    # The datasets' metadata and the negative source, not the arrays or the data phase's PPO run.
    assert (dest / "data" / "expert_100" / "metadata.json").read_text() == '{"total_steps": 100}'
    assert not (dest / "data" / "expert_100" / "main_data.hdf5").exists()
    assert not (dest / "data" / "undertrained_ppo").exists()
    assert (dest / "negative_source.json").read_text() == '{"steps": 4096}'
    assert json.loads((dest / PUBLISHED).read_text())["significant_digits"] == 7
    # Each evaluation reads back bit for bit, and the report regenerates byte-identical.
    for seed in (0, 1, 2):
        a, b = read_run(src / "mixgail" / f"seed_{seed}"), read_run(dest / "runs" / "mixgail" / f"seed_{seed}")
        assert a.scaled.tobytes() == b.scaled.tobytes() and a.laps.tobytes() == b.laps.tobytes()
    before = _report_files(dest)
    assert before == _report_files(src)  # the report files themselves are copied
    write_report(dest)
    assert _report_files(dest) == before


def test_datasets_are_published_compressed_and_read_back_bit_for_bit(tmp_path: Path, capsys) -> None:
    import dataclasses

    import h5py
    import numpy as np

    from mixgail.data.collect import collect
    from mixgail.data.demonstrations import load_demonstrations, save_demonstrations

    src = _experiment(tmp_path / "exp")
    (src / "data" / "expert_100" / "main_data.hdf5").unlink()  # a stand-in, not HDF5
    dataset = save_demonstrations(collect("mixgail/Racing-v0", "scripted", 300, "expert", seed=0, score_reference=False),
                                  src / "data" / "expert_300")
    assert main(["publish", str(src), str(tmp_path / "meta")]) == 0  # by default: the metadata only
    assert not (tmp_path / "meta" / "data" / "expert_300" / "main_data.hdf5").exists()
    assert main(["publish", str(src), str(tmp_path / "pub"), "--datasets"]) == 0
    published = tmp_path / "pub" / "data" / "expert_300"
    a, b = load_demonstrations(dataset), load_demonstrations(published)
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and x.tobytes() == y.tobytes(), f.name
        elif isinstance(x, dict):
            assert x.keys() == y.keys() and all(np.array_equal(x[k], y[k]) for k in x), f.name
        else:
            assert x == y, f.name
    with h5py.File(published / "main_data.hdf5") as handle:
        assert handle["episode_0/observations"].compression == "gzip"
    assert (published / "main_data.hdf5").stat().st_size < 0.8 * (dataset / "main_data.hdf5").stat().st_size
    # A data file that is no HDF5: one line, nothing written.
    (src / "data" / "expert_100" / "main_data.hdf5").write_bytes(b"not hdf5")
    capsys.readouterr()
    assert main(["publish", str(src), str(tmp_path / "bad"), "--datasets"]) == 1
    err = capsys.readouterr().err
    assert "not a readable HDF5 file" in err and len(err.strip().splitlines()) == 1 and not (tmp_path / "bad").exists()


def test_a_committed_folder_publishes_to_the_same_report(tmp_path: Path) -> None:
    # A real table: Table III on RCCar-v0 (10 runs), regenerated from its published copy.
    dest = tmp_path / "rccar_table3"
    publish(RESULTS / "rccar_table3", dest)
    write_report(dest)
    for name in ("table.md", "table.csv"):
        assert (dest / name).read_bytes() == (RESULTS / "rccar_table3" / name).read_bytes()


def test_a_run_shared_by_two_folders_is_stored_once_and_followed(tmp_path: Path) -> None:
    tree = tmp_path / "results"
    _experiment(tree / "table1")
    variants = _experiment(tree / "table1_variants")
    _run(variants, "Variant", "mixgail", 0, [0.0, 0.1, 0.2, 0.3])  # a run of its own
    shutil.rmtree(variants / "mixgail" / "seed_2")
    _run(variants, "MixGAIL", "mixgail", 2, [0.0, 0.7, 0.9, 0.95], jitter=0.01)  # same config, other rows
    write_report(variants)
    dest = tmp_path / "pub"
    result = publish(tree, dest)
    assert result.runs == 13
    reused = sorted(str(run) for run, _ in result.reused)
    assert reused == [f"table1_variants/runs/{m}/seed_{s}" for m, s in
                      [("gail", 0), ("gail", 1), ("gail", 2), ("mixgail", 0), ("mixgail", 1)]]
    ref = dest / "table1_variants" / "runs" / "gail" / "seed_0"
    assert sorted(p.name for p in ref.iterdir()) == [REUSED_RUN]
    assert json.loads((ref / REUSED_RUN).read_text())["from"] == "../../../../table1/runs/gail/seed_0"
    assert (dest / "table1_variants" / "runs" / "mixgail" / "seed_2" / "progress.csv").is_file()
    # The report follows the references: the same tables as the source's, its runs counted here.
    before = _report_files(dest / "table1_variants")
    report = write_report(dest / "table1_variants")
    assert _report_files(dest / "table1_variants") == before == _report_files(variants)
    assert all(r.path.is_relative_to(dest / "table1_variants") for runs in report.runs.values() for r in runs)
    # Publishing the published tree again gives the same tree.
    again = publish(dest, tmp_path / "again")
    assert sorted(map(str, (r for r, _ in again.reused))) == reused
    for path in dest.rglob("*"):
        if path.is_file():
            assert (tmp_path / "again" / path.relative_to(dest)).read_bytes() == path.read_bytes(), path


def _reference(run_dir: Path, target: str) -> None:
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / REUSED_RUN).write_text(json.dumps({"from": target, "why": "test"}))


def test_a_reference_is_followed_through_a_chain(tmp_path: Path) -> None:
    _run(tmp_path / "a", "GAIL", "gail", 0, [0.0, 0.5, 0.9])
    _reference(tmp_path / "b" / "gail" / "seed_0", "../../../a/gail/seed_0")
    _reference(tmp_path / "c" / "gail" / "seed_0", "../../../b/gail/seed_0")
    run = read_run(tmp_path / "c" / "gail" / "seed_0")
    assert run.path == tmp_path / "c" / "gail" / "seed_0" and run.label == "GAIL"
    assert run.scaled.tolist() == read_run(tmp_path / "a" / "gail" / "seed_0").scaled.tolist()


@pytest.mark.parametrize("case", ["dangling", "cycle", "self", "both", "not json", "no from"])
def test_broken_references_give_one_line_errors(tmp_path: Path, capsys, case: str) -> None:
    exp = tmp_path / "exp"
    _run(exp, "GAIL", "gail", 0, [0.0, 0.5, 0.9])
    ref = exp / "mixgail" / "seed_0"
    if case == "dangling":
        _reference(ref, "../../../elsewhere/seed_0")
        expected = "a dangling reference"
    elif case == "cycle":
        _reference(ref, "../seed_1")
        _reference(exp / "mixgail" / "seed_1", "../seed_0")
        expected = "form a cycle"
    elif case == "self":
        _reference(ref, ".")
        expected = "form a cycle"
    elif case == "both":
        _reference(ref, "../../gail/seed_0")
        (ref / "config.json").write_text("{}")
        expected = "also holds a config.json"
    elif case == "not json":
        ref.mkdir(parents=True)
        (ref / REUSED_RUN).write_text("{")
        expected = "not a reference to a run"
    else:
        ref.mkdir(parents=True)
        (ref / REUSED_RUN).write_text('{"why": "x"}')
        expected = "not a reference to a run"
    with pytest.raises(MixgailError, match=expected):
        build_report(exp)
    assert main(["report", str(exp)]) == 1
    err = capsys.readouterr().err
    assert err.startswith("error: ") and expected in err and len(err.strip().splitlines()) == 1
    assert not (exp / "table.md").exists()  # nothing written
    assert main(["publish", str(exp), str(tmp_path / "pub")]) == 1
    assert expected in capsys.readouterr().err and not (tmp_path / "pub").exists()


def test_publish_refuses_a_dest_it_did_not_make(tmp_path: Path, capsys) -> None:
    src = _experiment(tmp_path / "exp")
    mine = tmp_path / "notes"
    mine.mkdir()
    (mine / "todo.txt").write_text("keep me")
    for force in ([], ["--force"]):
        assert main(["publish", str(src), str(mine), *force]) == 1
        err = capsys.readouterr().err
        assert err.startswith("error: ") and len(err.strip().splitlines()) == 1
    assert "not a tree mixgail publish made" in err
    assert sorted(p.name for p in mine.iterdir()) == ["todo.txt"] and (mine / "todo.txt").read_text() == "keep me"
    # A tree publish made: refused without --force, replaced with it.
    dest = tmp_path / "pub"
    assert main(["publish", str(src), str(dest)]) == 0
    assert "6 runs (6 stored, 0 reused) in " in capsys.readouterr().out
    assert main(["publish", str(src), str(dest)]) == 1
    assert "already exists (pass --force" in capsys.readouterr().err
    (dest / "stale.md").write_text("from an older publish")
    assert main(["publish", str(src), str(dest), "--force"]) == 0
    assert not (dest / "stale.md").exists() and (dest / "runs" / "gail" / "seed_0" / "progress.csv").is_file()
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".") and "lock" not in p.name] == []  # no temporaries
    # Bad paths: one line, nothing written.
    (tmp_path / "afile").write_text("")
    for args, expected in ([str(tmp_path / "missing"), str(tmp_path / "x")], "is not a directory"), \
                          ([str(src), str(src / "pub")], "overlap"), \
                          ([str(src), str(tmp_path / "afile" / "x")], "is a file"), \
                          ([str(tmp_path / "notes"), str(tmp_path / "y")], "no run directories"):
        assert main(["publish", *args]) == 1
        assert expected in capsys.readouterr().err
        assert not (tmp_path / "x").exists() and not (src / "pub").exists() and not (tmp_path / "y").exists()


def test_committed_results_stay_light() -> None:
    # Issue 28: the checkout's docs/results <= 25 MiB. A run folder holds the published format
    # only (write new results with `mixgail publish`): the kept columns, or a reference.
    total = sum(p.stat().st_size for p in RESULTS.rglob("*") if p.is_file())
    assert total <= 25 * 2**20, f"docs/results holds {total / 2**20:.1f} MiB"
    kept = set(REPORT_COLUMNS) | set(ANALYSIS_COLUMNS)
    stored: dict[tuple[str, bytes], Path] = {}
    for progress in sorted(RESULTS.rglob("progress.csv")):
        with progress.open(newline="") as f:
            header = next(csv.reader(f))
        assert set(header) <= kept, f"{progress}: not published (mixgail publish): {sorted(set(header) - kept)[:3]}"
        # Stored once: a run equal to another folder's is a reference to it.
        key = (json.dumps(json.loads((progress.parent / "config.json").read_text()), sort_keys=True), progress.read_bytes())
        assert key not in stored, f"{progress.parent} is a copy of {stored[key]}: publish the tree to store it once"
        stored[key] = progress.parent
    for ref in RESULTS.rglob(REUSED_RUN):
        read_run(ref.parent)  # every reference leads to a run


def test_published_sources_remake_the_same_datasets(tmp_path, monkeypatch) -> None:
    """--sources publishes the negatives' checkpoint, the records and the datasets' SHA-256; a
    new experiment directory given the published stage.json and data/ remakes every dataset
    from them (no PPO run trained again) and finds the same bytes."""
    import json
    import shutil

    from mixgail.experiments import presets
    from mixgail.experiments.presets import make_preset
    from mixgail.experiments.runner import run_experiment
    from mixgail.experiments.stage import Draw

    env = "mixgail/RCCar-v0"
    monkeypatch.setitem(presets.NEGATIVE_TRAIN_STEPS, env, 2048)
    tiny = {"num_envs": 4, "rollout_steps": 32, "eval_every": 128, "eval_episodes": 2, "critic_epochs": 1}
    preset = make_preset("matrix", env, steps=256, pairs=64)
    quiet = {"workers": 1, "show_progress": False}
    run_experiment(preset, 1, tmp_path / "exp", overrides=tiny, draw=Draw("dev", 1), log=lambda line: None, **quiet)
    publish(tmp_path / "exp", tmp_path / "pub", sources=True)
    data = tmp_path / "pub" / "data"
    manifest = json.loads((data / "datasets.sha256.json").read_text())
    assert sorted(manifest) == sorted(p.name for p in (tmp_path / "exp" / "data").glob("*_*") if p.is_dir()
                                      and (p / "main_data.hdf5").exists())
    assert not list(data.rglob("main_data.hdf5"))  # the arrays themselves are not published
    assert list((data / "undertrained_ppo" / "checkpoints").glob("policy_*.pt"))
    shutil.rmtree(tmp_path / "exp")  # nothing may come from the original directory
    again = tmp_path / "again"
    again.mkdir()
    shutil.copy(tmp_path / "pub" / "stage.json", again / "stage.json")
    shutil.copytree(data, again / "data")
    lines: list[str] = []
    run_experiment(preset, 1, again, overrides=tiny, draw=Draw("dev", 1), log=lines.append, **quiet)
    assert not any("training an under-trained PPO" in line for line in lines), lines
    assert sum("the same bytes as the published dataset" in line for line in lines) == len(manifest), lines
