"""Top-view ``rgb_array`` renderer shared by the envs, and writing a drive to GIF / MP4.

Drawing uses Pillow only (no window, no pygame). The track itself (surface, walls, start and
finish lines) does not change between frames, so it is drawn once per (track, size, view) and
cached; each frame pastes the cars, rays and trail on a copy.

Colours: grass green background, grey drivable surface, light walls, a white start line and a
black-and-white finish line (open tracks), a red car (others orange), yellow sensor rays, a
blue trail.
"""

from __future__ import annotations

import contextlib
import functools
import os
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image, ImageDraw

from mixgail.envs.track import Track
from mixgail.errors import MixgailError
from mixgail.outputs import temp_sibling

__all__ = [
    "CAR_COLOUR",
    "DriveRecord",
    "caption_frame",
    "record_drive",
    "record_policy_gif",
    "render_top_view",
    "write_animation",
]

GRASS = (52, 102, 52)
ASPHALT = (92, 92, 96)
WALL = (235, 235, 225)
RAY = (250, 215, 40)
TRAIL = (60, 140, 250)
CAR_COLOUR = (220, 30, 30)
OTHER_CARS = (250, 140, 20)
# Car body (length, width) in metres per track scale; a car is drawn at least _MIN_CAR_PX long.
_CAR_SIZE = {"rc": (0.45, 0.22), "racing": (4.6, 1.9)}
_MIN_CAR_PX = 9.0
_CACHE: OrderedDict = OrderedDict()
_CACHE_SIZE = 8


class _View:
    """World (metres, y up) -> pixel (x right, y down) transform."""

    def __init__(self, track: Track, size: tuple[int, int], view: Sequence[float] | None):
        h, w = size
        if view is None:
            x0, y0, x1, y1 = track.bounds
            pad = 0.04 * max(x1 - x0, y1 - y0)
            x0, y0, x1, y1 = x0 - pad, y0 - pad, x1 + pad, y1 + pad
        else:
            cx, cy, span = (float(v) for v in view)
            x0, x1 = cx - span / 2, cx + span / 2
            y0, y1 = cy - span / 2, cy + span / 2
        self.scale = min(w / (x1 - x0), h / (y1 - y0))  # pixels per metre
        # Centre the world box in the image.
        self.ox = 0.5 * (w - self.scale * (x1 - x0)) - self.scale * x0
        self.oy = 0.5 * (h - self.scale * (y1 - y0)) + self.scale * y1

    def __call__(self, xy: np.ndarray) -> np.ndarray:
        xy = np.asarray(xy, dtype=np.float64)
        return np.stack([self.ox + self.scale * xy[..., 0], self.oy - self.scale * xy[..., 1]], -1)


def _background(track: Track, size: tuple[int, int], view: Sequence[float] | None,
                tf: _View) -> Image.Image:
    key = (id(track), size, None if view is None else tuple(view))
    hit = _CACHE.get(key)
    if hit is not None and hit[0] is track:
        _CACHE.move_to_end(key)
        return hit[1]
    h, w = size
    img = Image.new("RGB", (w, h), GRASS)
    draw = ImageDraw.Draw(img)
    left, right = tf(track.left_edge), tf(track.right_edge)
    n = left.shape[0]
    n_seg = n if track.closed else n - 1
    for i in range(n_seg):
        j = (i + 1) % n
        quad = [tuple(left[i]), tuple(left[j]), tuple(right[j]), tuple(right[i])]
        draw.polygon(quad, fill=ASPHALT, outline=ASPHALT)
    wall_px = max(1, round(min(3.0, 0.04 * tf.scale * float(track.half_width.mean()))))
    for a, b in tf(track.walls):
        draw.line([tuple(a), tuple(b)], fill=WALL, width=wall_px)
    # Start line across the track at start_s; an open track also gets a chequered finish.
    _line_across(draw, track, tf, track.start_s, [(255, 255, 255)], wall_px)
    if not track.closed:
        _line_across(draw, track, tf, track.length, [(0, 0, 0), (255, 255, 255)], wall_px + 1)
    _CACHE[key] = (track, img)
    if len(_CACHE) > _CACHE_SIZE:
        _CACHE.popitem(last=False)
    return img


def _line_across(draw: ImageDraw.ImageDraw, track: Track, tf: _View, s: float,
                 colours: list[tuple[int, int, int]], width: int) -> None:
    p = track.point_at(min(s, track.length - 1e-9))[0]
    h = track.heading_at(min(s, track.length - 1e-9))[0]
    nrm = np.array([-np.sin(h), np.cos(h)])
    hw = float(track.half_width_at(min(s, track.length - 1e-9))[0])
    k = 8 if len(colours) > 1 else 1
    ends = np.linspace(-hw, hw, k + 1)
    for i in range(k):
        a, b = tf(p + ends[i] * nrm), tf(p + ends[i + 1] * nrm)
        draw.line([tuple(a), tuple(b)], fill=colours[i % len(colours)], width=width)


def _car_polygon(pose: np.ndarray, length: float, width: float, tf: _View) -> list[tuple]:
    x, y, yaw = pose
    c, s = np.cos(yaw), np.sin(yaw)
    corners = np.array([[0.5, 0.5], [0.5, -0.5], [-0.5, -0.5], [-0.5, 0.5]]) * [length, width]
    world = np.stack([x + c * corners[:, 0] - s * corners[:, 1],
                      y + s * corners[:, 0] + c * corners[:, 1]], axis=1)
    return [tuple(p) for p in tf(world)]


def render_top_view(
    track: Track,
    poses: np.ndarray,
    rays: np.ndarray | None = None,
    size: tuple[int, int] = (480, 480),
    trail: np.ndarray | None = None,
    *,
    view: Sequence[float] | None = None,
    car_size: tuple[float, float] | None = None,
) -> np.ndarray:
    """Draw the track from above with cars, their sensor rays and a trail.

    Args:
        track: the track.
        poses: (K, 3) car poses [x, y, yaw] (metres, radians); the first car is red.
        rays: (K', R, 2) ray end points (world metres) of the first K' <= K cars, drawn
            from each car's position.
        size: (H, W) image size in pixels.
        trail: (P, 2) points (e.g. the first car's past positions), drawn as a line.
        view: (cx, cy, span) a square window of ``span`` metres centred on (cx, cy); None
            shows the whole track.
        car_size: (length, width) of the car body in metres (default per track scale).

    Returns:
        (H, W, 3) uint8 image.
    """
    size = (int(size[0]), int(size[1]))
    if size[0] <= 0 or size[1] <= 0:
        raise ValueError(f"size must be positive (H, W), got {size}")
    poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    tf = _View(track, size, view)
    img = _background(track, size, view, tf).copy()
    draw = ImageDraw.Draw(img)
    if trail is not None and len(trail) > 1:
        draw.line([tuple(p) for p in tf(np.asarray(trail).reshape(-1, 2))], fill=TRAIL, width=2)
    if rays is not None:
        rays = np.asarray(rays, dtype=np.float64)
        if rays.ndim != 3 or rays.shape[0] > poses.shape[0] or rays.shape[2] != 2:
            raise ValueError(f"rays must be (K' <= {poses.shape[0]}, R, 2), got {rays.shape}")
        for pose, ends in zip(poses, rays):
            o = tuple(tf(pose[:2]))
            for e in tf(ends):
                draw.line([o, tuple(e)], fill=RAY, width=1)
    length, width = car_size or _CAR_SIZE.get(
        track.scale, (0.6 * float(track.half_width.mean()), 0.3 * float(track.half_width.mean())))
    # Keep the car visible on a whole-circuit view (a 4.6 m car on a 4 km track is < 1 px).
    grow = max(1.0, _MIN_CAR_PX / (length * tf.scale))
    for k in range(poses.shape[0] - 1, -1, -1):  # the first car on top
        colour = CAR_COLOUR if k == 0 else OTHER_CARS
        draw.polygon(_car_polygon(poses[k], length * grow, width * grow, tf), fill=colour,
                     outline=(20, 20, 20))
        # A nose dot shows the heading.
        x, y, yaw = poses[k]
        nose = tf(np.array([x + 0.4 * length * grow * np.cos(yaw),
                            y + 0.4 * length * grow * np.sin(yaw)]))
        r = max(1.0, 0.12 * width * grow * tf.scale)
        draw.ellipse([nose[0] - r, nose[1] - r, nose[0] + r, nose[1] + r], fill=(255, 255, 255))
    return np.asarray(img, dtype=np.uint8)


def write_animation(frames: Sequence[np.ndarray], path: str | Path, fps: float = 20.0) -> Path:
    """Write (H, W, 3) uint8 frames to a ``.gif`` or ``.mp4`` file.

    GIFs are written with Pillow; MP4 needs imageio's ffmpeg plugin (``pip install
    imageio-ffmpeg``), and its absence is a :class:`MixgailError` naming that command.
    """
    path = Path(path)
    if not frames:
        raise MixgailError("no frames to write")
    _check_format(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temp_sibling(path)  # written whole, then renamed: a full disk never leaves half a file
    try:
        _write_frames(frames, tmp, fps)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def _write_frames(frames: Sequence[np.ndarray], path: Path, fps: float) -> None:
    if path.suffix.lower() == ".gif":
        images = [Image.fromarray(np.asarray(f, dtype=np.uint8)) for f in frames]
        # One palette for all frames (stable colours, small file), taken from the first,
        # middle and last frames so that colours appearing later (the trail) are in it.
        picks = [np.asarray(frames[i], dtype=np.uint8) for i in
                 sorted({0, len(frames) // 2, len(frames) - 1})]
        pal = Image.fromarray(np.concatenate(picks, axis=0)).quantize(
            colors=64, method=Image.Quantize.MEDIANCUT)
        q = [im.quantize(palette=pal, dither=Image.Dither.NONE) for im in images]
        q[0].save(path, save_all=True, append_images=q[1:], duration=round(1000 / fps),
                  loop=0, optimize=False)
    else:
        import imageio.v2 as iio

        with iio.get_writer(path, fps=fps, macro_block_size=1) as writer:
            for f in frames:
                writer.append_data(np.asarray(f, dtype=np.uint8))


def _check_format(path: Path) -> None:
    """Fail early (before a drive) on a format that cannot be written here."""
    suffix = path.suffix.lower()
    if suffix == ".mp4":
        try:
            import imageio_ffmpeg  # noqa: F401  (the plugin imageio needs for mp4)
        except ImportError:
            raise MixgailError(
                f"writing {path.name} needs imageio's ffmpeg plugin: "
                "pip install imageio-ffmpeg (or write a .gif)"
            ) from None
    elif suffix != ".gif":
        raise MixgailError(f"unsupported animation format {suffix!r} for {path} (use .gif or .mp4)")


@dataclass(frozen=True)
class DriveRecord:
    """What :func:`record_drive` wrote and how the drive went."""

    path: Path
    env_id: str
    frames: int
    steps: int
    episode_return: float
    terminated: bool
    truncated: bool
    final_info: dict[str, Any]


def record_drive(
    env_id: str | None,
    policy: Any,
    out: str | Path,
    *,
    seed: int = 0,
    max_steps: int | None = None,
    track: str | None = None,
    every: int = 1,
    fps: float | None = None,
    title: str | None = None,
) -> DriveRecord:
    """Drive one episode with a policy and write it as an animation (``.gif`` / ``.mp4``).

    Args:
        env_id: a registered id (``RCCar-v0`` resolves to ``mixgail/RCCar-v0``); None takes
            the checkpoint's env (and is an error with ``policy="scripted"``).
        policy: ``"scripted"`` (the pure-pursuit driver), the path of a policy checkpoint
            (:meth:`mixgail.nets.policy.Policy.load`) or a loaded policy (anything with
            ``act(obs (B, D) float32, deterministic=True) -> (B, A)`` and ``env_id``); a
            policy acts deterministically.
        out: output file; its suffix picks the format.
        seed: the episode's reset seed.
        max_steps: stop after this many steps (default: the env's time limit).
        track: the env's ``track=`` argument (default: the env's own default).
        every: keep every ``every``-th frame (long drives make big GIFs).
        fps: frames per second of the animation (default: the env's rate / ``every``).
        title: the caption's first part, the driver (default: ``scripted driver``, or the
            checkpoint's method, run seed and training steps from its metadata); every frame
            is captioned ``TITLE | episode seed S | step T | return R`` (R so far).

    Raises:
        MixgailError: unknown env, unreadable checkpoint, policy for another env, bad values.
    """
    import gymnasium as gym

    from mixgail.envs.make import resolve_env_id

    if every < 1:
        raise MixgailError(f"every must be >= 1, got {every}")
    if max_steps is not None and max_steps < 1:
        raise MixgailError(f"max_steps must be >= 1, got {max_steps}")
    out = Path(out)
    _check_format(out)
    net = None
    if isinstance(policy, (str, Path)) and str(policy) != "scripted":
        from mixgail.nets.policy import Policy

        net = Policy.load(policy, env_id=resolve_env_id(env_id) if env_id else None)
    elif not isinstance(policy, (str, Path)):
        net = policy
    if net is not None:
        env_id = env_id or net.env_id
    if env_id is None:
        raise MixgailError("the scripted driver needs an env id (--env)")
    env_id = resolve_env_id(env_id)
    kwargs: dict[str, Any] = {"render_mode": "rgb_array"}
    if track is not None:
        kwargs["track"] = track
    env = gym.make(env_id, **kwargs)
    try:
        if net is None:
            from mixgail.envs.scripted import make_scripted_driver

            driver = make_scripted_driver(env, seed=seed)

            def act(obs: np.ndarray) -> np.ndarray:
                return driver(obs[None])[0]
        else:
            obs_dim = getattr(net, "obs_dim", None)
            if obs_dim is not None and (obs_dim,) != tuple(env.observation_space.shape):
                raise MixgailError(f"the policy's observation size {obs_dim} does not match "
                                   f"{env_id}'s {tuple(env.observation_space.shape)}")

            def act(obs: np.ndarray) -> np.ndarray:
                return net.act(np.asarray(obs, dtype=np.float32)[None], deterministic=True)[0]

        title = title if title is not None else drive_title(net)

        def caption(frame: np.ndarray) -> np.ndarray:
            return caption_frame(frame, f"{title} | episode seed {seed} | step {steps} | return {total:.4g}")

        obs, info = env.reset(seed=seed)
        total, steps = 0.0, 0
        frames = [caption(_first_frame(env, env_id))]
        limit = max_steps if max_steps is not None else (env.spec.max_episode_steps or 10**9)
        terminated, truncated = False, False
        while steps < limit and not (terminated or truncated):
            obs, reward, terminated, truncated, info = env.step(act(obs))
            total += float(reward)
            steps += 1
            if steps % every == 0 or terminated or truncated or steps == limit:
                frames.append(caption(env.render()))
        rate = fps if fps is not None else env.metadata.get("render_fps", 20) / every
    except BaseException:
        with contextlib.suppress(Exception):  # a renderer that failed to start may fail to close
            env.close()
        raise
    env.close()
    write_animation(frames, out, fps=rate)
    return DriveRecord(path=out, env_id=env_id, frames=len(frames), steps=steps,
                       episode_return=total, terminated=bool(terminated),
                       truncated=bool(truncated), final_info=dict(info))


CAPTION_PX = 16
"""Height of the caption strip above each frame of a drive."""


@functools.cache
def _caption_font() -> Any:
    from PIL import ImageFont

    return ImageFont.load_default(size=11)


def caption_frame(frame: np.ndarray, text: str) -> np.ndarray:
    """``frame (H, W, 3)`` with a dark strip of :data:`CAPTION_PX` rows above it holding
    ``text``: (H + CAPTION_PX, W, 3) uint8."""
    frame = np.asarray(frame, dtype=np.uint8)
    strip = Image.new("RGB", (frame.shape[1], CAPTION_PX), (24, 24, 24))
    ImageDraw.Draw(strip).text((4, 2), text, fill=(240, 240, 240), font=_caption_font())
    return np.concatenate([np.asarray(strip, dtype=np.uint8), frame], axis=0)


def drive_title(policy: Any) -> str:
    """Who drives, for the caption: ``scripted driver`` (None) or a checkpoint's method, run
    seed and training env steps, as far as its metadata says."""
    if policy is None:
        return "scripted driver"
    meta = getattr(policy, "metadata", None) or {}
    parts = [str(meta.get("label") or meta.get("algo") or "policy")]
    if "seed" in meta:
        parts.append(f"run seed {meta['seed']}")
    if "env_steps" in meta:
        parts.append(f"{int(meta['env_steps']):,} env steps")
    return ", ".join(parts)


def _first_frame(env: Any, env_id: str) -> np.ndarray:
    """The first ``env.render()``, with a renderer that cannot start here as one MixgailError
    naming the fix (pygame for classic control, an OpenGL platform for MuJoCo)."""
    import gc
    import sys
    import warnings

    import gymnasium as gym

    hook = sys.unraisablehook
    sys.unraisablehook = lambda _: None  # a half-made MuJoCo viewer complains as it is freed
    try:
        try:
            with warnings.catch_warnings():
                warnings.filterwarnings("ignore", module="glfw")  # "DISPLAY is missing": said below
                return env.render()
        except gym.error.DependencyNotInstalled as exc:
            if "pygame" in str(exc):
                message = f'rendering {env_id} needs pygame: pip install "gymnasium[classic_control]"'
            else:
                message = f"rendering {env_id} needs a package that is not installed: {exc}"
        except Exception as exc:
            message = _opengl_message(exc, env_id)
            if message is None:
                raise
        gc.collect()  # the failed viewer goes now, while its complaints are muted
    finally:
        sys.unraisablehook = hook
    raise MixgailError(message)


def _opengl_message(exc: Exception, env_id: str) -> str | None:
    """The fix for a MuJoCo renderer without an OpenGL platform (None: not such a failure)."""
    import traceback

    frames = [frame.filename for frame in traceback.extract_tb(exc.__traceback__)]
    if not any("mujoco" in name for name in frames) and type(exc).__module__.split(".")[0] != "mujoco":
        return None
    gl = os.environ.get("MUJOCO_GL")
    if gl == "egl":
        hint = "MUJOCO_GL=egl failed too: install EGL (libegl1) or run it where there is a display"
    elif gl:
        hint = f"MUJOCO_GL={gl} does not work here: run it with MUJOCO_GL=egl"
    else:
        hint = "run it headless with MUJOCO_GL=egl (e.g. MUJOCO_GL=egl mixgail render ...)"
    return f"rendering {env_id} needs an OpenGL context and none could be made; {hint}"


def record_policy_gif(env_id: str, policy: Any, path: str | Path, seed: int = 0,
                      **kwargs: Any) -> DriveRecord:
    """:func:`record_drive` for a loaded policy (or ``"scripted"``, or a checkpoint path)."""
    return record_drive(env_id, policy, path, seed=seed, **kwargs)
