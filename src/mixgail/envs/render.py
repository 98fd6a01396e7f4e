"""Top-view ``rgb_array`` renderer shared by the envs, and the caption strip of a drive's frames.

Drawing only: driving an episode and writing it to GIF / MP4 is :mod:`mixgail.drive`, which
sits above the envs, their drivers and the policies. Drawing uses Pillow only (no window, no
pygame). The track itself (surface, walls, start and finish lines) does not change between
frames, so it is drawn once per (track, size, view) and cached; each frame pastes the cars,
rays and trail on a copy.

Colours: grass green background, grey drivable surface, light walls, a white start line and a
black-and-white finish line (open tracks), a red car (others orange), yellow sensor rays, a
blue trail.
"""

from __future__ import annotations

import functools
from collections import OrderedDict
from collections.abc import Sequence
from typing import Any

import numpy as np
from PIL import Image, ImageDraw

from mixgail.envs.track import Track

__all__ = [
    "CAPTION_PX",
    "CAR_COLOUR",
    "caption_frame",
    "render_top_view",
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
