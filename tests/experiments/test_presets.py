"""Presets: the methods of each table, and choosing some of them (--methods)."""

from __future__ import annotations

import pytest

from mixgail.cli import main
from mixgail.errors import MixgailError
from mixgail.experiments.presets import make_preset, select_methods

ENV = "mixgail/Racing-v0"


def test_select_methods_keeps_the_named_methods_in_the_presets_order() -> None:
    preset = make_preset("table1", ENV)
    chosen = select_methods(preset, ["gradient", "MG (decay)"])  # a slug and a label, out of order
    assert [m.label for m in chosen.methods] == ["MG (decay)", "Gradient"]
    assert chosen.methods[0] == preset.methods[1] and chosen.steps == preset.steps
    assert select_methods(preset, ["mg-decay", "MG (DECAY)"]).methods == (preset.methods[1],)


@pytest.mark.parametrize("names, message", [
    (["nope"], r"--methods nope: not a method of table1; its methods: GAIL, MG \(decay\), MG \(const\), Gradient"),
    ([" ", ""], "--methods names no method"),
])
def test_select_methods_refuses_what_the_preset_lacks(names, message) -> None:
    with pytest.raises(MixgailError, match=message):
        select_methods(make_preset("table1", ENV), names)


def test_an_unknown_method_on_the_command_line_is_one_line_and_writes_nothing(tmp_path, capsys) -> None:
    out = tmp_path / "exp"
    assert main(["experiment", "matrix", "--env", ENV, "--methods", "MixGAIL,GAIL (ppo)", "--out", str(out)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--methods GAIL (ppo): not a method of matrix" in err[0], err
    assert not out.exists()
