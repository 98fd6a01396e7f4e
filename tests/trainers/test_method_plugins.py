"""A method from another package (issue 30): one file and one entry-point line make ``--algo
NAME``, with nothing of mixgail's patched (trainers/factories.py ``PLUGIN_GROUP``). The plugin
lives in a temporary directory that only a subprocess's PYTHONPATH sees, so this test process's
registries stay as they are."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from mixgail.data.demonstrations import Demonstrations, save_demonstrations
from mixgail.trainers.factories import METHODS

PLUGIN = '''
"""A toy method: GAIL with its reward at half weight."""
from mixgail.algos.weights import FixedWeights
from mixgail.trainers.factories import METHODS, MethodSpec


def _half(config):
    return FixedWeights({"gail": 0.5})


SPEC = MethodSpec(("gail",), _half)  # reads no method settings, as GAIL
BROKEN = "not a MethodSpec"
'''

ENTRY_POINTS = """[mixgail.methods]
half-gail = toy_method:SPEC
gail = toy_method:SPEC
broken = toy_method:BROKEN
missing = no_such_module:SPEC
[mixgail.offline_methods]
offline-broken = toy_method:SPEC
"""


def _plugin_dir(root: Path) -> Path:
    """A directory holding the toy method's module and an installed-distribution record of it."""
    root.mkdir()
    (root / "toy_method.py").write_text(PLUGIN)
    info = root / "toy_method-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: toy-method\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(ENTRY_POINTS)
    return root


def _mixgail(args: list[str], plugin: Path, cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(plugin), os.environ.get("PYTHONPATH", "")])}
    return subprocess.run([sys.executable, "-m", "mixgail", *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=300)  # fmt: skip


def test_a_method_from_another_package_trains_under_its_own_name(tmp_path: Path,
                                                                 pendulum_expert: Demonstrations) -> None:
    plugin = _plugin_dir(tmp_path / "plugin")
    expert = save_demonstrations(pendulum_expert, tmp_path / "expert")
    done = _mixgail(["train", "--algo", "half-gail", "--env", "Pendulum-v1", "--expert", str(expert), "--steps", "192",
                     "--num-envs", "2", "--rollout-steps", "96", "--eval-episodes", "2", "-q",
                     "--out", str(tmp_path / "run")], plugin, tmp_path)  # fmt: skip
    assert done.returncode == 0, done.stderr
    config = json.loads((tmp_path / "run" / "config.json").read_text())
    assert config["algo"] == "half-gail" and "eta0" not in config  # GAIL's unused fields, as declared
    # The bad entries are left out, one warning line each, and the built-in gail stays the built-in.
    for name, why in (("gail", "the name is taken"), ("broken", "not a MethodSpec"), ("missing", "failed to load"),
                      ("offline-broken", "not an OfflineMethod")):
        assert f"method plugin {name!r}" in done.stderr and why in done.stderr, done.stderr
    listed = _mixgail(["train", "--help"], plugin, tmp_path)
    assert listed.returncode == 0 and "half-gail" in listed.stdout
    assert "half-gail" not in METHODS  # this process never saw the plugin
