"""Built-in circuits and seeded procedural tracks.

Every layout is a shape; a *scale* turns it into metres:

===========  ===============================  ==========================================
scale        used by                           geometry
===========  ===============================  ==========================================
``"rc"``     ``mixgail/RCCar-v0``              walls 1.5 m apart, tens of metres long,
                                               wall panels numbered every 1 m
``"racing"`` ``mixgail/Racing-v0``             12 m wide, 1-4 km, panels every 50 m
===========  ===============================  ==========================================

``make_track(name, seed=None, scale=None)`` builds a layout at a scale; ``scale=None`` picks
the layout's own scale (``"rc"`` for ``"corridor"``, ``"racing"`` for the circuits). Each env
asks for the scale it needs, so ``RCCarEnv(track="oval")`` drives a 40 m oval and
``RacingEnv(track="oval")`` a 1.6 km one.

Layouts (:data:`TRACK_NAMES`):

* ``corridor``: open, like the paper's RC car course: a walled corridor with right-angle
  turns and a U-turn, from a start (capped behind the car) to a finish.
* ``oval``: closed, two straights and two half circles.
* ``technical``: closed, two hairpins (one each way), right-angle corners and a chicane.
* ``fast``: closed, long straights and sweeping bends.
* ``random``: closed, seeded procedural circuits (:func:`random_layout`): random radii at
  jittered angles, smoothed by a periodic cubic B-spline, and rejected until the curvature is
  bounded (radius >= 2 half widths) and distinct parts of the circuit keep apart.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mixgail.envs.track import Track, build_track
from mixgail.errors import MixgailError

__all__ = ["SCALES", "TRACK_NAMES", "TrackScale", "make_track", "random_layout"]

TRACK_NAMES: tuple[str, ...] = ("corridor", "oval", "technical", "fast", "random")


@dataclass(frozen=True)
class TrackScale:
    """How a layout becomes metres."""

    half_width: float  # drivable half width, m
    ds: float  # centre-line sample spacing, m
    panel_length: float  # wall numbering step, m
    lengths: dict  # layout name -> total centre-line length, m
    start_s: float  # where cars start on open tracks, m (room behind for the car)


SCALES: dict[str, TrackScale] = {
    "rc": TrackScale(
        half_width=0.75, ds=0.05, panel_length=1.0, start_s=0.6,
        lengths={"corridor": 45.0, "oval": 40.0, "technical": 80.0, "fast": 110.0,
                 "random": 60.0},
    ),
    "racing": TrackScale(
        half_width=6.0, ds=2.0, panel_length=50.0, start_s=10.0,
        lengths={"corridor": 800.0, "oval": 1600.0, "technical": 2200.0, "fast": 4000.0,
                 "random": 2500.0},
    ),
}
_NATIVE_SCALE = {"corridor": "rc", "oval": "racing", "technical": "racing", "fast": "racing",
                 "random": "racing"}
# Random circuits: curvature * half width at most this (radius >= 2 half widths), and parts
# of the circuit more than this many half widths apart along it must stay this far apart.
_RANDOM_MAX_KAPPA_HW = 0.5
_RANDOM_MIN_GAP_HW = 4.0


# ----------------------------------------------------------------------- shapes
def _turtle(pieces: list[tuple[float, float]], step: float = 0.01) -> np.ndarray:
    """Polyline from (length, turn) pieces: turn = 0 is a straight, else an arc that turns
    by ``turn`` radians (+ left) over ``length``. Starts at the origin heading +x."""
    pts = [np.zeros(2)]
    heading = 0.0
    pos = np.zeros(2)
    for length, turn in pieces:
        n = max(int(np.ceil(length / step)), 1)
        for _ in range(n):
            h = heading + 0.5 * turn / n  # midpoint heading: exact chord of the arc
            pos = pos + (length / n) * np.array([np.cos(h), np.sin(h)])
            heading += turn / n
            pts.append(pos)
    return np.asarray(pts)


def _bspline_closed(ctrl: np.ndarray, samples_per_span: int = 300) -> np.ndarray:
    """Dense points of the periodic uniform cubic B-spline with control points ``ctrl``."""
    k = ctrl.shape[0]
    u = np.linspace(0.0, 1.0, samples_per_span, endpoint=False)
    # Uniform cubic B-spline basis (C2 continuous: curvature is continuous).
    basis = np.stack([(1 - u) ** 3, 3 * u**3 - 6 * u**2 + 4, -3 * u**3 + 3 * u**2 + 3 * u + 1,
                      u**3], axis=1) / 6.0
    out = []
    for i in range(k):
        p = ctrl[[(i - 1) % k, i, (i + 1) % k, (i + 2) % k]]
        out.append(basis @ p)
    return np.vstack(out)


def _corridor() -> tuple[np.ndarray, bool]:
    q, h = np.pi / 2, np.pi
    # Unit lengths are metres at the "rc" scale (45 m); other scales stretch it.
    pieces = [(6.0, 0), (1.6 * q, q), (4.0, 0), (1.6 * q, -q), (5.0, 0), (1.6 * q, -q),
              (2.5, 0), (1.6 * h, h), (2.5, 0), (1.6 * q, -q), (2.0, 0)]
    return _turtle(pieces), False


def _oval() -> tuple[np.ndarray, bool]:
    r, straight = 1.0, 1.6
    pts = _turtle([(straight, 0), (np.pi * r, np.pi), (straight, 0), (np.pi * r, np.pi)])
    return pts[:-1], True


def _closed_turtle(pieces: list[tuple[float, float]], free: tuple[int, int]) -> np.ndarray:
    """A closed turtle loop: the lengths of the two straights ``free`` (non-parallel) are
    solved so that the path ends where it started (the turns must add up to 2 pi)."""
    pieces = list(pieces)

    def end(lengths: np.ndarray) -> np.ndarray:
        for i, ln in zip(free, lengths):
            pieces[i] = (float(ln), 0.0)
        return _turtle(pieces)[-1]

    x0 = np.array([pieces[free[0]][0], pieces[free[1]][0]])
    e0 = end(x0)
    jac = np.stack([end(x0 + np.eye(2)[k]) - e0 for k in range(2)], axis=1)
    x = x0 - np.linalg.solve(jac, e0)  # the end point is affine in straight lengths
    if (x <= 0).any():
        raise AssertionError(f"layout does not close with positive straights: {x}")
    end(x)
    return _turtle(pieces)[:-1]


def _technical() -> tuple[np.ndarray, bool]:
    d, r = np.pi / 180.0, 1.2
    # Main straight, a left hairpin and a right hairpin, 90-degree corners and a chicane.
    pieces = [(10.0, 0), (np.pi, 90 * d), (5.0, 0), (np.pi * r, 180 * d), (2.0, 0),
              (np.pi * r, -180 * d), (3.0, 0), (np.pi, 90 * d), (3.0, 0),
              (0.75 * np.pi, 90 * d), (1.0, 0), (np.pi / 2, -30 * d), (np.pi, 60 * d),
              (np.pi / 2, -30 * d), (np.pi, 90 * d)]
    return _closed_turtle(pieces, free=(0, 10)), True


def _fast() -> tuple[np.ndarray, bool]:
    ctrl = np.array([
        [0, 0], [10, 0], [20, 0], [27, 1.5], [29, 6], [26, 10], [20, 11], [15, 14],
        [8, 15], [1, 13.5], [-4, 10], [-5, 4], [-3.5, 0.5],
    ], dtype=float)
    return _bspline_closed(ctrl), True


def random_layout(rng: np.random.Generator) -> tuple[np.ndarray, bool]:
    """One draw of a closed circuit shape (unit scale; validity is checked by the caller)."""
    k = int(rng.integers(8, 15))
    # Jittered angles keep the control points in order around the centre: a star-shaped
    # control polygon, so the smoothed loop rarely crosses itself (the caller checks).
    base = np.linspace(0.0, 2.0 * np.pi, k, endpoint=False)
    ang = base + rng.uniform(-0.35, 0.35, size=k) * (2.0 * np.pi / k)
    rad = rng.uniform(0.35, 1.0, size=k)
    ctrl = np.stack([rad * np.cos(ang), rad * np.sin(ang)], axis=1)
    return _bspline_closed(ctrl), True


_LAYOUTS = {"corridor": _corridor, "oval": _oval, "technical": _technical, "fast": _fast}


# -------------------------------------------------------------------- building
def _scaled(points: np.ndarray, closed: bool, length: float) -> np.ndarray:
    """Scale a shape uniformly so that its centre line is ``length`` metres long."""
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1).sum()
    if closed:
        seg += np.linalg.norm(points[0] - points[-1])
    return (points - points[0]) * (length / seg)


def _self_clearance(track: Track) -> float:
    """Smallest distance between centre points more than pi half widths apart along the
    circuit, divided by the half width (measures how close distinct parts come)."""
    c = track.centre
    hw = float(track.half_width.mean())
    step = max(1, int(hw / (4 * (track.length / len(c)))))
    sub = c[::step]
    ssub = track.s[::step]
    d = np.linalg.norm(sub[:, None, :] - sub[None, :, :], axis=2)
    gap = np.abs(ssub[:, None] - ssub[None, :])
    if track.closed:
        gap = np.minimum(gap, track.length - gap)
    far = gap > np.pi * _RANDOM_MIN_GAP_HW * hw
    return float(d[far].min() / hw) if far.any() else np.inf


def _random_track(seed: int | None, sc: TrackScale, scale: str) -> Track:
    rng = np.random.default_rng(seed)
    for _ in range(500):
        pts, closed = random_layout(rng)
        pts = _scaled(pts, closed, sc.lengths["random"])
        try:
            track = build_track(
                "random", pts, sc.half_width, closed=closed, ds=sc.ds,
                panel_length=sc.panel_length, scale=scale, seed=seed,
                max_curvature_width=_RANDOM_MAX_KAPPA_HW,
            )
        except MixgailError:
            continue  # too tight a curve: draw again
        if _self_clearance(track) >= _RANDOM_MIN_GAP_HW:
            return track
    raise MixgailError(f"could not draw a valid random track for seed {seed}")  # pragma: no cover


def make_track(name: str, seed: int | None = None, scale: str | None = None) -> Track:
    """Build a built-in track.

    Args:
        name: one of :data:`TRACK_NAMES`.
        seed: the seed of a ``"random"`` track (None: fresh entropy); ignored otherwise.
        scale: ``"rc"``, ``"racing"`` or None for the layout's own scale (see module doc).

    Raises:
        MixgailError: (a ValueError) for an unknown name or scale.
    """
    if name not in TRACK_NAMES:
        raise MixgailError(f"unknown track {name!r}; known tracks: {', '.join(TRACK_NAMES)}")
    scale = _NATIVE_SCALE[name] if scale is None else scale
    if scale not in SCALES:
        raise MixgailError(f"unknown track scale {scale!r}; known scales: {', '.join(SCALES)}")
    sc = SCALES[scale]
    if name == "random":
        return _random_track(seed, sc, scale)
    pts, closed = _LAYOUTS[name]()
    pts = _scaled(pts, closed, sc.lengths[name])
    return build_track(
        name, pts, sc.half_width, closed=closed, ds=sc.ds, panel_length=sc.panel_length,
        start_s=0.0 if closed else sc.start_s, scale=scale, seed=None,
    )
