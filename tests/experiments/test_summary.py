"""`mixgail summary`: one table over several experiments, with a verdict per comparison."""

from __future__ import annotations

import json
from pathlib import Path

from mixgail.cli import main
from mixgail.experiments.summary import compare, render_summary


def _run(root: Path, env: str, label: str, algo: str, seed: int, curve: list[float]) -> None:
    d = root / label.replace(" ", "_") / f"seed_{seed}"
    d.mkdir(parents=True)
    (d / "config.json").write_text(json.dumps({"label": label, "algo": algo, "seed": seed, "env": env,
                                               "steps": 1000 * (len(curve) - 1)}))
    rows = ["env_steps,scaled_performance"] + [f"{k * 1000},{v}" for k, v in enumerate(curve)]
    (d / "progress.csv").write_text("\n".join(rows) + "\n")


def _experiment(root: Path, env: str, mix: float, paper: float) -> Path:
    """5 seeds each: GAIL ends near 0.5; MixGAIL and MixGAIL (paper) end near ``mix`` / ``paper``."""
    for seed in range(5):
        jitter = 0.01 * seed
        _run(root, env, "GAIL", "gail", seed, [0.0, 0.3, 0.5 + jitter])
        _run(root, env, "MixGAIL", "mixgail", seed, [0.0, mix - 0.2, mix + jitter])
        _run(root, env, "MixGAIL (paper)", "mixgail", seed, [0.0, paper - 0.2, paper + jitter])
    return root


def test_verdicts_and_the_target_count(tmp_path: Path) -> None:
    ahead = _experiment(tmp_path / "a", "EnvA-v0", mix=0.95, paper=0.6)   # every MixGAIL seed above every GAIL seed
    behind = _experiment(tmp_path / "b", "EnvB-v0", mix=0.2, paper=0.5)   # every seed below
    comparisons = compare(ahead) + compare(behind)
    by = {(c.env, c.method, c.baseline): c for c in comparisons}
    a = by[("EnvA-v0", "MixGAIL", "GAIL")]
    assert a.poi_auc.value == 1.0 and a.poi_auc.low == 1.0 and a.verdict == "ahead" and a.reached == 5
    assert by[("EnvA-v0", "MixGAIL", "MixGAIL (paper)")].verdict == "ahead"
    b = by[("EnvB-v0", "MixGAIL", "GAIL")]
    assert b.poi_auc.value == 0.0 and b.verdict == "behind"
    text = render_summary(comparisons)
    assert "on 1 of 2 envs (EnvA-v0); significantly behind GAIL on 1 (EnvB-v0)" in text


def test_summary_command_writes_the_table_and_refuses_a_directory_as_out(tmp_path: Path, capsys) -> None:
    exp = _experiment(tmp_path / "a", "EnvA-v0", mix=0.95, paper=0.6)
    assert main(["summary", str(exp), "--out", str(tmp_path / "summary.md")]) == 0
    assert "| EnvA-v0 | MixGAIL vs GAIL | 5/5 vs 0/5 |" in (tmp_path / "summary.md").read_text()
    capsys.readouterr()
    assert main(["summary", str(exp), "--out", str(tmp_path)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is a directory" in err[0]
    assert main(["summary", str(tmp_path / "missing")]) == 1
