import pytest
import torch

from mixgail.checkpoint import atomic_write_text, load_checkpoint, save_checkpoint
from mixgail.errors import MixgailError


def test_round_trip_and_kind(tmp_path):
    path = tmp_path / "sub" / "ckpt.pt"
    state = {"kind": "thing", "w": torch.arange(3.0), "n": 5, "s": "x", "l": [1, 2], "d": {"a": 1.5}}
    save_checkpoint(path, state)
    loaded = load_checkpoint(path, kind="thing")
    assert torch.equal(loaded["w"], state["w"]) and loaded["d"] == {"a": 1.5}
    with pytest.raises(MixgailError, match="expected a 'policy' checkpoint"):
        load_checkpoint(path, kind="policy")
    assert [p.name for p in path.parent.iterdir()] == ["ckpt.pt"]  # no temp file left behind


def test_corrupt_truncated_and_foreign_files(tmp_path):
    good = tmp_path / "good.pt"
    save_checkpoint(good, {"kind": "thing", "w": torch.randn(1000)})
    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"this is not a checkpoint at all")
    for path in (truncated, garbage):
        with pytest.raises(MixgailError, match=f"cannot read checkpoint {path}"):
            load_checkpoint(path)
    foreign = tmp_path / "foreign.pt"
    torch.save({"w": torch.zeros(2)}, foreign)
    with pytest.raises(MixgailError, match="is not a mixgail checkpoint"):
        load_checkpoint(foreign)
    with pytest.raises(MixgailError, match="not found"):
        load_checkpoint(tmp_path / "missing.pt")


def test_unsafe_objects_are_refused(tmp_path):
    from fractions import Fraction  # any class outside the weights-only allowlist

    path = tmp_path / "unsafe.pt"
    torch.save({"mixgail_checkpoint": 1, "obj": Fraction(1, 3)}, path)
    with pytest.raises(MixgailError, match="refused checkpoint .*fractions.Fraction"):  # why, not "corrupt"
        load_checkpoint(path)


def test_atomic_write_replaces(tmp_path):
    path = tmp_path / "a.txt"
    atomic_write_text(path, "one")
    atomic_write_text(path, "two")
    assert path.read_text() == "two"
    assert len(list(tmp_path.iterdir())) == 1
