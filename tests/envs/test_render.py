"""Top-view rendering, animations and the `mixgail render` command."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from PIL import Image

import mixgail  # noqa: F401  (registers the envs)
from mixgail.cli import main
from mixgail.drive import drive_title, record_drive, record_policy_gif, write_animation
from mixgail.envs.rccar import RCCarEnv
from mixgail.envs.rccar_vector import RCCarVectorEnv
from mixgail.envs.render import CAPTION_PX, CAR_COLOUR, RAY, caption_frame, render_top_view
from mixgail.envs.tracks import make_track
from mixgail.errors import MixgailError


def colour_mask(img: np.ndarray, colour: tuple[int, int, int]) -> np.ndarray:
    return (img == np.asarray(colour, dtype=np.uint8)).all(axis=-1)


def test_image_shape_and_the_car_where_it_should_be():
    tr = make_track("corridor")
    s = 20.0
    (x, y), yaw = tr.point_at(s)[0], tr.heading_at(s)[0]
    img = render_top_view(tr, np.array([[x, y, yaw]]), size=(240, 320))
    assert img.shape == (240, 320, 3) and img.dtype == np.uint8
    empty = render_top_view(tr, np.zeros((0, 3)), size=(240, 320))
    assert not colour_mask(empty, CAR_COLOUR).any()
    red = colour_mask(img, CAR_COLOUR)
    assert red.sum() >= 10  # the car is drawn, and in red
    # ... at the pixel where the world point (x, y) lands: the whole corridor (bounds plus a
    # 4% margin) is fitted into the image with y up.
    x0, y0, x1, y1 = tr.bounds
    pad = 0.04 * max(x1 - x0, y1 - y0)
    scale = min(320 / (x1 - x0 + 2 * pad), 240 / (y1 - y0 + 2 * pad))
    px = 0.5 * (320 - scale * (x1 - x0 + 2 * pad)) + scale * (x - x0 + pad)
    py = 0.5 * (240 - scale * (y1 - y0 + 2 * pad)) + scale * (y1 + pad - y)
    rows, cols = np.nonzero(red)
    assert abs(cols.mean() - px) < 3 and abs(rows.mean() - py) < 3
    # Only the car's neighbourhood changed.
    changed = (img != empty).any(axis=-1)
    rows, cols = np.nonzero(changed)
    assert np.abs(cols - px).max() < 12 and np.abs(rows - py).max() < 12


def test_env_render_shows_car_rays_and_caches_background():
    env = gym.make("mixgail/RCCar-v0", render_mode="rgb_array", render_size=(200, 300))
    env.reset(seed=0)
    for _ in range(40):
        env.step(np.array([0.0], dtype=np.float32))
    img = env.render()
    assert img.shape == (200, 300, 3)
    assert colour_mask(img, CAR_COLOUR).sum() >= 5
    assert colour_mask(img, RAY).sum() >= 20
    assert np.array_equal(env.render(), img)  # rendering does not change state
    venv = RCCarVectorEnv(3, render_mode="rgb_array")
    venv.reset(seed=0)
    assert venv.render().shape == (400, 400, 3)


def test_render_without_mode_returns_none():
    env = RCCarEnv()
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.render() is None


def test_bad_render_arguments():
    tr = make_track("oval", scale="rc")
    with pytest.raises(ValueError, match="size"):
        render_top_view(tr, np.zeros((1, 3)), size=(0, 10))
    with pytest.raises(ValueError, match="rays"):
        render_top_view(tr, np.zeros((1, 3)), rays=np.zeros((2, 5, 2)))


def test_write_gif_and_formats(tmp_path: Path):
    frames = [np.full((20, 30, 3), v, dtype=np.uint8) for v in (0, 120, 250)]
    path = write_animation(frames, tmp_path / "a.gif", fps=10)
    with Image.open(path) as im:
        assert im.n_frames == 3 and im.size == (30, 20)
    with pytest.raises(MixgailError, match="use .gif or .mp4"):
        write_animation(frames, tmp_path / "a.avi")
    with pytest.raises(MixgailError, match="no frames"):
        write_animation([], tmp_path / "b.gif")
    if importlib.util.find_spec("imageio_ffmpeg") is None:
        with pytest.raises(MixgailError, match="imageio-ffmpeg"):
            write_animation(frames, tmp_path / "a.mp4")


def test_record_drive_scripted(tmp_path: Path):
    rec = record_drive("RCCar-v0", "scripted", tmp_path / "d.gif", seed=1, max_steps=30, every=2)
    assert rec.env_id == "mixgail/RCCar-v0" and rec.steps == 30 and rec.frames == 16
    assert not rec.terminated and rec.final_info["progress"] > 0
    with Image.open(rec.path) as im:
        assert im.n_frames == 16 and im.size == (400, 400 + CAPTION_PX)  # the caption strip on top


def test_cli_render_scripted_and_errors(tmp_path: Path, capsys: pytest.CaptureFixture):
    out = tmp_path / "drive.gif"
    code = main(["render", "--env", "mixgail/RCCar-v0", "--policy", "scripted", "--out",
                 str(out), "--seed", "2", "--max-steps", "25", "--track", "oval"])
    assert code == 0 and out.is_file()
    assert "25 steps" in capsys.readouterr().out
    assert main(["render", "--out", str(tmp_path / "x.gif"), "--track", "monza"]) == 1
    assert "known tracks" in capsys.readouterr().err
    assert main(["render", "--out", str(tmp_path / "x.gif"), "--env", "Nope-v0"]) == 1
    assert "unknown env" in capsys.readouterr().err
    assert main(["render", "--out", str(tmp_path / "x.gif"), "--policy", "missing.pt"]) == 1
    assert "missing.pt" in capsys.readouterr().err


def test_cli_render_checkpoint(tmp_path: Path, capsys: pytest.CaptureFixture):
    import torch

    from mixgail.nets.policy import Policy

    env = gym.make("mixgail/RCCar-v0")
    torch.manual_seed(0)
    policy = Policy.for_env("mixgail/RCCar-v0", env.observation_space, env.action_space)
    ckpt = tmp_path / "policy.pt"
    policy.save(ckpt)
    out = tmp_path / "policy.gif"
    # --env defaults to the checkpoint's env.
    assert main(["render", "--policy", str(ckpt), "--out", str(out), "--max-steps", "10"]) == 0
    assert out.is_file() and "mixgail/RCCar-v0" in capsys.readouterr().out
    # A loaded policy object works too (what the demo calls).
    rec = record_policy_gif("mixgail/RCCar-v0", policy, tmp_path / "obj.gif", seed=1, max_steps=5)
    assert rec.steps == 5 and rec.frames == 6


class _ZeroPolicy:
    """A stand-in policy: zero actions for an env with ``act_dim`` actions."""

    def __init__(self, env_id: str, act_dim: int) -> None:
        self.env_id, self.act_dim = env_id, act_dim

    def act(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        return np.zeros((len(obs), self.act_dim), dtype=np.float32)


@pytest.mark.skipif(importlib.util.find_spec("pygame") is not None, reason="pygame is installed here")
def test_classic_control_without_pygame_is_one_line_naming_the_extra(tmp_path: Path):
    with pytest.raises(MixgailError) as caught:
        record_drive("Pendulum-v1", _ZeroPolicy("Pendulum-v1", 1), tmp_path / "p.gif", max_steps=2)
    assert str(caught.value) == 'rendering Pendulum-v1 needs pygame: pip install "gymnasium[classic_control]"'
    assert not (tmp_path / "p.gif").exists()


def test_missing_render_dependency_is_one_line(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    """The same message where pygame is installed: the failure as Gymnasium raises it."""

    def no_pygame(self):  # noqa: ANN001
        raise gym.error.DependencyNotInstalled('pygame is not installed, run `pip install "gymnasium[classic_control]"`')

    from gymnasium.envs.classic_control.pendulum import PendulumEnv

    monkeypatch.setattr(PendulumEnv, "render", no_pygame)
    with pytest.raises(MixgailError, match=r'^rendering Pendulum-v1 needs pygame: pip install "gymnasium\[classic_control\]"$'):
        record_drive("Pendulum-v1", _ZeroPolicy("Pendulum-v1", 1), tmp_path / "p.gif", max_steps=2)


@pytest.mark.skipif(importlib.util.find_spec("mujoco") is None, reason="MuJoCo is not installed")
@pytest.mark.parametrize("gl", ["", "osmesa"])
def test_mujoco_without_an_opengl_platform_names_mujoco_gl_egl(gl: str, tmp_path: Path):
    """A fresh process (MuJoCo reads MUJOCO_GL once): no display and no MUJOCO_GL, or osmesa
    without its library, is one line naming MUJOCO_GL=egl (issue 14's 72-line traceback)."""
    import os
    import subprocess
    import sys

    script = (
        "import numpy as np, sys\n"
        "from mixgail.drive import record_drive\n"
        "class P:\n"
        "    env_id = 'Hopper-v5'\n"
        "    def act(self, obs, deterministic=True): return np.zeros((len(obs), 3), np.float32)\n"
        "from mixgail.errors import MixgailError\n"
        "try:\n"
        f"    record_drive('Hopper-v5', P(), {str(tmp_path / 'h.gif')!r}, max_steps=2)\n"
        "except MixgailError as exc:\n"
        "    print(exc); sys.exit(1)\n"
    )
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "MUJOCO_GL", "PYOPENGL_PLATFORM")}
    if gl:
        env["MUJOCO_GL"] = gl
    env["PYTHONPATH"] = str(Path(__file__).resolve().parents[2] / "src")
    proc = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=120)
    if proc.returncode == 0:
        pytest.skip("this machine has an OpenGL platform for MuJoCo")
    assert proc.returncode == 1 and proc.stderr == "", proc.stderr
    line = proc.stdout.strip()
    assert line.startswith("rendering Hopper-v5 needs an OpenGL context") and "MUJOCO_GL=egl" in line, line
    if gl:
        assert "MUJOCO_GL=osmesa does not work here" in line


def test_gif_frames_carry_a_caption(tmp_path: Path):
    rec = record_drive("RCCar-v0", "scripted", tmp_path / "d.gif", seed=1, max_steps=4, title="gail, run seed 3")
    with Image.open(rec.path) as im:
        im.seek(2)
        frame = np.asarray(im.convert("RGB"))
    strip = frame[:CAPTION_PX]
    assert (strip.max(axis=-1) < 60).mean() > 0.8 and (strip.min(axis=-1) > 180).any()  # light text on dark
    # The same text drawn by hand matches the stored frame: the caption names the step.
    expected = caption_frame(np.zeros((400, 400, 3), np.uint8), "gail, run seed 3 | episode seed 1 | step 2 | return")
    assert np.abs(strip[:, :150].astype(int) - expected[:CAPTION_PX, :150].astype(int)).max() < 40


def test_drive_title_from_checkpoint_metadata():
    class P:
        metadata = {"algo": "mixgail", "label": "MixGAIL (exp)", "seed": 2, "env_steps": 100_000}

    assert drive_title(None) == "scripted driver"
    assert drive_title(P()) == "MixGAIL (exp), run seed 2, 100,000 env steps"
