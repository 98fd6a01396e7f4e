"""`mixgail datasets mix` and `datasets add-reference --from` end to end on RCCar-v0 (issue 30,
item 3): an unlabelled pool of scripted expert drives and noisy crashes, its ground truth, its
score scale, and the bad input that must fail in one line with nothing written."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mixgail.cli import main
from mixgail.data.demonstrations import load_demonstrations


def run(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    code = main(list(args))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def assert_one_line_error(code: int, err: str, *fragments: str) -> None:
    lines = err.strip().splitlines()
    assert code == 1 and len(lines) == 1 and lines[0].startswith("error: "), err
    for fragment in fragments:
        assert fragment in lines[0], err


@pytest.fixture(scope="module")
def sets(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """A 300-pair scripted expert set (with its score reference) and 200 crashed pairs of the
    same driver with --noise 0.6."""
    root = tmp_path_factory.mktemp("sets")
    common = ["--env", "RCCar-v0", "--policy", "scripted", "--quiet"]
    assert main(["collect", *common, "--pairs", "300", "--label", "expert", "--seed", "0",
                 "--out", str(root / "expert")]) == 0  # fmt: skip
    assert main(["collect", *common, "--noise", "0.6", "--crashed-only", "--pairs", "200", "--label", "negative",
                 "--seed", "1", "--out", str(root / "negative")]) == 0  # fmt: skip
    return {"expert": root / "expert", "negative": root / "negative", "root": root}


def test_mix_writes_a_pool_with_its_ground_truth_and_the_experts_scale(
    sets: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "pool"
    code, stdout, err = run(capsys, "datasets", "mix", str(sets["expert"]), str(sets["negative"]), "--seed", "3",
                            "--confidence", "labels", "--out", str(out))  # fmt: skip
    assert code == 0, err
    assert "500 unlabelled pairs" in stdout and "300 expert pairs" in stdout and "200 negative pairs" in stdout
    assert "score reference on the 10 evaluation episodes" in stdout
    pool = load_demonstrations(out, env="RCCar-v0")
    expert, negative = load_demonstrations(sets["expert"]), load_demonstrations(sets["negative"])
    assert pool.label == "unlabelled" and pool.num_pairs == 500
    assert pool.ground_truth() == {"expert": {"episodes": expert.num_episodes, "pairs": 300},
                                   "negative": {"episodes": negative.num_episodes, "pairs": 200}}  # fmt: skip
    np.testing.assert_array_equal(pool.confidence, (pool.pair_labels == "expert").astype(np.float32))
    assert pool.score_reference == expert.score_reference
    assert pool.mixed_from["sets"][1] == {"path": str(sets["negative"]), "label": "negative", "pairs": 200,
                                          "episodes": negative.num_episodes}  # fmt: skip
    blind = pool.without_labels()
    assert {ep.label for ep in blind.episodes} == {"unlabelled"} and not blind.infos
    code, stdout, err = run(capsys, "datasets", "info", str(out))
    assert code == 0, err
    for text in ("unlabelled", "ground truth", "expert: ", "negative: ", "mixed from", "confidence", "mean 0.6"):
        assert text in stdout, text


def test_bad_input_is_one_line_and_writes_nothing(
    sets: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pool = tmp_path / "pool"
    assert main(["datasets", "mix", str(sets["expert"]), str(sets["negative"]), "--seed", "0", "--out", str(pool)]) == 0
    capsys.readouterr()
    out = tmp_path / "out"
    # A pool is no input of a pool; an unknown --confidence; a pool is not collected.
    for args, fragments in [
        (("datasets", "mix", str(sets["expert"]), str(pool), "--seed", "0", "--out", str(out)),
         ("is labelled 'unlabelled'", "a pool is mixed from expert and negative sets")),
        (("datasets", "mix", str(sets["expert"]), "--seed", "0", "--confidence", "guess", "--out", str(out)),
         ("--confidence must be one of keep, labels",)),
        (("collect", "--env", "RCCar-v0", "--policy", "scripted", "--pairs", "10", "--label", "unlabelled",
          "--seed", "0", "--out", str(out)), ("--label unlabelled", "mixgail datasets mix")),
        # An unlabelled pool is neither expert nor negative data for a trainer (the trainers' label check).
        (("train", "--algo", "bc", "--env", "RCCar-v0", "--expert", str(pool), "--steps", "10", "--out", str(out)),
         ("is labelled 'unlabelled', not 'expert'",)),
        (("train", "--algo", "gail", "--env", "RCCar-v0", "--expert", str(pool), "--steps", "10", "--out", str(out)),
         ("labelled 'unlabelled', not 'expert'",)),
        (("train", "--algo", "mixgail", "--env", "RCCar-v0", "--expert", str(sets["expert"]), "--negative", str(pool),
          "--steps", "10", "--out", str(out)), ("labelled 'unlabelled', not 'negative'",)),
        # A negative set's recorded source is no expert: the expert is named or the reference copied.
        (("datasets", "add-reference", str(sets["negative"])), ("is a negative dataset", "--policy", "--from")),
        (("datasets", "add-reference", str(pool), "--from", str(pool), "--policy", "scripted"), ("give one of them",)),
    ]:  # fmt: skip
        code, _, err = run(capsys, *args)
        assert_one_line_error(code, err, *fragments)
        assert not out.exists(), args
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pool"]


def test_add_reference_from_the_expert_set(sets: dict[str, Path], tmp_path: Path, capsys) -> None:
    import shutil

    negative = tmp_path / "negative"
    shutil.copytree(sets["negative"], negative)
    assert load_demonstrations(negative).score_reference is None
    code, stdout, err = run(capsys, "datasets", "add-reference", str(negative), "--from", str(sets["expert"]))
    assert code == 0, err
    assert "copied from" in stdout
    assert load_demonstrations(negative).score_reference == load_demonstrations(sets["expert"]).score_reference
    # A pool of a negative set alone has no expert scale until one is added.
    pool = tmp_path / "pool"
    code, stdout, err = run(capsys, "datasets", "mix", str(sets["negative"]), "--seed", "0", "--out", str(pool))
    assert code == 0, err
    assert "no expert set with a score reference" in stdout
    assert load_demonstrations(pool).score_reference is None
