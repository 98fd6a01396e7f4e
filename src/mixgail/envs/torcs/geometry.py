"""The main track of a TORCS run, as the robot dumps it, and a brute-force range finder.

The robot ray-casts its 19 range finders analytically (line and circle intersections, segment
by segment along the connected track). This module is the independent check: it reads the
segment table the robot writes (``TorcsEnv(track_dump=PATH)``) and measures the same
distances by *point membership*: it marches along the ray in small steps, finds the segment
under each sample by walking from the previous sample's segment (as TORCS's
``RtTrackGlobal2Local`` does: so a road that crosses this one is never mistaken for it), and
bisects the step where the ray leaves the track. No intersection formula is shared.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numba import njit

__all__ = ["TrackGeometry", "load_track_dump", "reference_ranges", "RANGE_OFFSETS"]

RANGE_OFFSETS = np.deg2rad(np.arange(-90.0, 91.0, 10.0))
"""Range finder directions relative to the car axis, clockwise (0 looks left)."""
TR_RGT, TR_LFT, TR_STR = 1, 2, 3

# Columns of the dump (see bridge.cpp dump_track).
_C = {name: i for i, name in enumerate(
    "id type length width lgfromstart ox oy dx dy cx cy r_in r_out cs arc sigma prev next".split())}


@dataclass(frozen=True)
class TrackGeometry:
    """Main-track segments (N rows, indexed by TORCS segment id)."""

    table: np.ndarray
    """(N, 18) float64, columns as in the robot's dump (id, type, length, ... prev, next)."""

    @property
    def length(self) -> float:
        """Track length along the centre line, m."""
        t = self.table
        return float((t[:, _C["lgfromstart"]] + t[:, _C["length"]]).max())

    def centre_line(self, spacing: float = 1.0) -> np.ndarray:
        """(M, 2) points of the centre line every ``spacing`` m (for plots and crossing tests)."""
        return self.centre_samples(spacing)[0]

    def centre_samples(self, spacing: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
        """The centre line every ``spacing`` m, (M, 2), and the track width there, (M,) m."""
        pts, widths = [], []
        for row in self.table[np.argsort(self.table[:, _C["lgfromstart"]])]:
            n = max(int(math.ceil(row[_C["length"]] / spacing)), 1)
            widths.extend([row[_C["width"]]] * n)
            for k in range(n):
                u = k / n
                if int(row[_C["type"]]) == TR_STR:
                    w = 0.5 * row[_C["width"]]
                    ox, oy, dx, dy = row[_C["ox"]], row[_C["oy"]], row[_C["dx"]], row[_C["dy"]]
                    s = u * row[_C["length"]]
                    pts.append((ox + s * dx - w * dy, oy + s * dy + w * dx))
                else:
                    r = 0.5 * (row[_C["r_in"]] + row[_C["r_out"]])
                    ang = row[_C["cs"]] + row[_C["sigma"]] * u * row[_C["arc"]]
                    pts.append((row[_C["cx"]] + r * math.cos(ang), row[_C["cy"]] + r * math.sin(ang)))
        return np.asarray(pts), np.asarray(widths, dtype=np.float64)

    def crosses_itself(self, spacing: float = 2.0) -> bool:
        """Whether the centre line crosses itself (a bridge over its own road)."""
        p = self.centre_line(spacing)
        a, b = p, np.roll(p, -1, axis=0)
        n = len(p)
        for i in range(n):
            # Segments far along the track from i (not neighbours) that intersect it.
            j = np.arange(n)
            far = np.minimum(np.abs(j - i), n - np.abs(j - i)) > 3
            d1 = _cross(b[i] - a[i], a[far] - a[i])
            d2 = _cross(b[i] - a[i], b[far] - a[i])
            d3 = _cross(b[far] - a[far], a[i] - a[far])
            d4 = _cross(b[far] - a[far], b[i] - a[far])
            if np.any((d1 * d2 < 0) & (d3 * d4 < 0)):
                return True
        return False


def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]


def load_track_dump(path: str | Path) -> TrackGeometry:
    """Read the robot's segment table."""
    table = np.loadtxt(path, comments="#", ndmin=2)
    order = np.argsort(table[:, 0])
    return TrackGeometry(table=table[order])


@njit(cache=True)
def _local(t, k, x, y):
    """(along, lateral-from-right) of (x, y) in segment k: ``along`` in [0, 1] inside."""
    if int(t[k, 1]) == TR_STR:
        rx, ry = x - t[k, 5], y - t[k, 6]
        s = rx * t[k, 7] + ry * t[k, 8]
        w = -rx * t[k, 8] + ry * t[k, 7]
        return s / t[k, 2], w
    qx, qy = x - t[k, 9], y - t[k, 10]
    arc, sigma = t[k, 14], t[k, 15]
    th = sigma * (math.atan2(qy, qx) - t[k, 13]) - 0.5 * arc
    th = (th + math.pi) % (2.0 * math.pi) - math.pi + 0.5 * arc
    r = math.sqrt(qx * qx + qy * qy)
    # Lateral position from the right edge: the outer edge for a left turn, inner for a right.
    w = t[k, 12] - r if sigma > 0 else r - t[k, 11]
    return th / arc, w


@njit(cache=True)
def _member(t, k, x, y):
    """Whether (x, y) lies on segment k, its span widened by 10 cm: TORCS stores the geometry
    in float32, so consecutive segments leave seams (micrometres between segments, up to a
    few centimetres where the lap closes, e.g. dirt-3) that TORCS's own walk, and the robot,
    step across as road."""
    u, w = _local(t, k, x, y)
    tol = 0.1 / t[k, 2]
    return -tol <= u <= 1.0 + tol and -1e-9 <= w <= t[k, 3] + 1e-9


@njit(cache=True)
def _locate(t, hint, x, y):
    """Walk from segment ``hint`` to the one under (x, y), as RtTrackGlobal2Local does
    (forwards or backwards, never turning round); returns (segment, on the track)."""
    k = hint
    moved = 0
    for _ in range(t.shape[0] + 2):
        u, w = _local(t, k, x, y)
        if u < 0.0 and moved < 1:
            k = int(t[k, 16])
            moved = -1
        elif u > 1.0 and moved > -1:
            k = int(t[k, 17])
            moved = 1
        else:
            break
    # A point on the boundary between two segments may stop the walk just past it.
    if _member(t, k, x, y):
        return k, True
    for j in (int(t[k, 16]), int(t[k, 17])):
        if _member(t, j, x, y):
            return j, True
    return k, False


@njit(cache=True)
def _march(t, seg, x, y, direction, max_range, step):
    """Distance along the ray to where it leaves the track (sampled, then bisected)."""
    ux, uy = math.cos(direction), math.sin(direction)
    k = seg
    prev_t = 0.0
    d = step
    while d < max_range + step:
        dd = min(d, max_range)
        k2, inside = _locate(t, k, x + dd * ux, y + dd * uy)
        if not inside:
            lo, hi, klo = prev_t, dd, k
            for _ in range(50):
                mid = 0.5 * (lo + hi)
                km, ins = _locate(t, klo, x + mid * ux, y + mid * uy)
                if ins:
                    lo, klo = mid, km
                else:
                    hi = mid
            return 0.5 * (lo + hi)
        k = k2
        prev_t = dd
        if dd >= max_range:
            break
        d += step
    return max_range


@njit(cache=True)
def _reference(t, segs, xs, ys, yaws, offsets, max_range, step, out):
    for i in range(xs.shape[0]):
        k, inside = _locate(t, int(segs[i]), xs[i], ys[i])
        for j in range(offsets.shape[0]):
            out[i, j] = _march(t, k, xs[i], ys[i], yaws[i] - offsets[j], max_range, step) \
                if inside else 0.0


def reference_ranges(track: TrackGeometry, x: np.ndarray, y: np.ndarray, yaw: np.ndarray,
                     seg: np.ndarray, max_range: float = 200.0, step: float = 0.25) -> np.ndarray:
    """Brute-force range finder readings (m) for cars at ``x, y`` heading ``yaw`` (all (K,))
    whose segment is ``seg`` (K,) (TORCS ids, a starting hint for the walk).

    Returns:
        (K, 19) float64 distances to the main track's edge (0 for a car off the track).
    """
    k = len(x)
    out = np.zeros((k, len(RANGE_OFFSETS)))
    _reference(np.ascontiguousarray(track.table), np.asarray(seg, dtype=np.float64),
               np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64),
               np.asarray(yaw, dtype=np.float64), RANGE_OFFSETS, float(max_range), float(step),
               out)
    return out
