"""Exact wall queries against a track's uniform grid: ray casting and nearest wall.

Both walk the :class:`~mixgail.envs.track.WallGrid` so that their cost grows with the
distance explored, not with the number of walls:

* rays traverse cells in order (Amanatides & Woo's DDA) and stop at the first cell whose far
  side lies beyond the closest hit found so far;
* nearest-wall searches grow square rings of cells around the point and stop once the ring's
  inner distance exceeds the best distance found.

The per-ray / per-point functions are numba ``njit`` functions so that the simulators can
call them from their own fused step kernels; :func:`cast_rays` and :func:`nearest_wall` are
the array front ends.
"""

from __future__ import annotations

import os

import numba as nb
import numpy as np

from mixgail.envs.track import Track

__all__ = ["cast_rays", "nearest_wall", "nearest_wall_point", "numba_parallel", "ray_distance"]

_PARALLEL_MIN_RAYS = 4096  # below this, thread start-up costs more than it saves


def numba_parallel() -> bool:
    """Whether batched kernels may use numba threads: ``MIXGAIL_NUMBA_PARALLEL=1``.

    Off by default: on a small machine shared with other jobs the threaded kernels compete for
    the cores and run slower than the serial ones (bench/env_speed.py compares them).
    """
    return os.environ.get("MIXGAIL_NUMBA_PARALLEL", "0") == "1"


@nb.njit(cache=True, inline="always")
def _ray_segment(ox, oy, dx, dy, ax, ay, bx, by):
    """Distance t >= 0 along the unit ray (o, d) to segment ab, or inf if it misses.

    Solves o + t d = a + u (b - a). The miss tests compare numerators against the
    denominator instead of dividing (most tested walls are misses); only a hit divides.
    """
    ex = bx - ax
    ey = by - ay
    denom = dx * ey - dy * ex
    wx = ax - ox
    wy = ay - oy
    num_t = wx * ey - wy * ex
    num_u = wx * dy - wy * dx
    if denom > 0.0:
        if num_t < 0.0 or num_u < 0.0 or num_u > denom:
            return np.inf
    elif denom < 0.0:
        if num_t > 0.0 or num_u > 0.0 or num_u < denom:
            return np.inf
    else:  # parallel (a grazing collinear ray counts as a miss)
        return np.inf
    return num_t / denom


@nb.njit(cache=True)
def ray_distance(walls, origin, cell, nx, ny, start, items, ox, oy, angle, max_range):
    """Distance from (ox, oy) along ``angle`` to the first wall, capped at ``max_range``."""
    dx = np.cos(angle)
    dy = np.sin(angle)
    gx0 = origin[0]
    gy0 = origin[1]
    # Enter the grid: clip the ray to the grid box (slab test).
    t_enter = 0.0
    t_leave = max_range
    for axis in range(2):
        o = ox if axis == 0 else oy
        d = dx if axis == 0 else dy
        lo = gx0 if axis == 0 else gy0
        hi = lo + (nx if axis == 0 else ny) * cell
        if d == 0.0:
            if o < lo or o > hi:
                return max_range
        else:
            t1 = (lo - o) / d
            t2 = (hi - o) / d
            if t1 > t2:
                t1, t2 = t2, t1
            t_enter = max(t_enter, t1)
            t_leave = min(t_leave, t2)
    if t_enter > t_leave:
        return max_range
    px = ox + t_enter * dx
    py = oy + t_enter * dy
    ix = min(max(int(np.floor((px - gx0) / cell)), 0), nx - 1)
    iy = min(max(int(np.floor((py - gy0) / cell)), 0), ny - 1)
    # DDA set-up: t at which the ray crosses the next vertical / horizontal cell line.
    if dx > 0.0:
        step_x = 1
        t_max_x = (gx0 + (ix + 1) * cell - ox) / dx
        t_delta_x = cell / dx
    elif dx < 0.0:
        step_x = -1
        t_max_x = (gx0 + ix * cell - ox) / dx
        t_delta_x = -cell / dx
    else:
        step_x = 0
        t_max_x = np.inf
        t_delta_x = np.inf
    if dy > 0.0:
        step_y = 1
        t_max_y = (gy0 + (iy + 1) * cell - oy) / dy
        t_delta_y = cell / dy
    elif dy < 0.0:
        step_y = -1
        t_max_y = (gy0 + iy * cell - oy) / dy
        t_delta_y = -cell / dy
    else:
        step_y = 0
        t_max_y = np.inf
        t_delta_y = np.inf
    best = np.inf
    while True:
        c = iy * nx + ix
        for k in range(start[c], start[c + 1]):
            w = items[k]
            t = _ray_segment(ox, oy, dx, dy, walls[w, 0, 0], walls[w, 0, 1],
                             walls[w, 1, 0], walls[w, 1, 1])
            best = min(best, t)
        t_exit = min(t_max_x, t_max_y)
        # Any hit in a later cell is further than t_exit: a hit before it is the answer.
        if best <= t_exit or t_exit > max_range:
            break
        if t_max_x < t_max_y:
            ix += step_x
            t_max_x += t_delta_x
            if ix < 0 or ix >= nx:
                break
        else:
            iy += step_y
            t_max_y += t_delta_y
            if iy < 0 or iy >= ny:
                break
    return min(best, max_range)


@nb.njit(cache=True, inline="always")
def _point_segment_sq(px, py, ax, ay, bx, by):
    """Squared distance from a point to segment ab."""
    vx = bx - ax
    vy = by - ay
    ll = vx * vx + vy * vy
    t = 0.0
    if ll > 0.0:
        t = ((px - ax) * vx + (py - ay) * vy) / ll
        t = min(max(t, 0.0), 1.0)
    ex = px - (ax + t * vx)
    ey = py - (ay + t * vy)
    return ex * ex + ey * ey


@nb.njit(cache=True)
def nearest_wall_point(walls, origin, cell, nx, ny, start, items, px, py):
    """(distance, wall id) of the wall nearest to (px, py); (inf, -1) if there are none.

    Ring r holds the cells at Chebyshev index distance r from the point's cell (clamped into
    the grid). Every wall outside rings 0..r is at least r * cell away, so the search stops
    once the best distance is within that bound.
    """
    cx = min(max(int(np.floor((px - origin[0]) / cell)), 0), nx - 1)
    cy = min(max(int(np.floor((py - origin[1]) / cell)), 0), ny - 1)
    best = np.inf
    best_w = -1
    r_max = max(nx, ny)
    for r in range(r_max + 1):
        for iy in range(cy - r, cy + r + 1):
            if iy < 0 or iy >= ny:
                continue
            on_edge_row = iy == cy - r or iy == cy + r
            ix = cx - r
            while ix <= cx + r:
                if 0 <= ix < nx:
                    c = iy * nx + ix
                    for k in range(start[c], start[c + 1]):
                        w = items[k]
                        d = _point_segment_sq(px, py, walls[w, 0, 0], walls[w, 0, 1],
                                              walls[w, 1, 0], walls[w, 1, 1])
                        if d < best:
                            best = d
                            best_w = w
                # Interior rows of the ring only have their two end cells.
                if on_edge_row or r == 0:
                    ix += 1
                else:
                    ix += 2 * r
        bound = r * cell
        if best_w >= 0 and best <= bound * bound:
            break
    return np.sqrt(best), best_w


@nb.njit(cache=True)
def _cast_serial(walls, origin, cell, nx, ny, start, items, origins, angles, max_range, out):
    for b in range(origins.shape[0]):
        for r in range(angles.shape[1]):
            out[b, r] = ray_distance(walls, origin, cell, nx, ny, start, items,
                                     origins[b, 0], origins[b, 1], angles[b, r], max_range)


@nb.njit(cache=True, parallel=True)
def _cast_parallel(walls, origin, cell, nx, ny, start, items, origins, angles, max_range, out):
    for b in nb.prange(origins.shape[0]):
        for r in range(angles.shape[1]):
            out[b, r] = ray_distance(walls, origin, cell, nx, ny, start, items,
                                     origins[b, 0], origins[b, 1], angles[b, r], max_range)


@nb.njit(cache=True)
def _nearest_batch(walls, origin, cell, nx, ny, start, items, xy, out_d, out_w):
    for b in range(xy.shape[0]):
        d, w = nearest_wall_point(walls, origin, cell, nx, ny, start, items, xy[b, 0], xy[b, 1])
        out_d[b] = d
        out_w[b] = w


def cast_rays(track: Track, origins: np.ndarray, angles: np.ndarray, max_range: float) -> np.ndarray:
    """Exact distances from each origin along each ray to the first wall.

    Args:
        track: the track whose walls block the rays.
        origins: (B, 2) ray origins, metres.
        angles: (B, R) world-frame ray directions, radians.
        max_range: sensor range; rays that hit nothing within it return ``max_range``.

    Returns:
        (B, R) float64 distances in [0, max_range].
    """
    origins = np.ascontiguousarray(np.asarray(origins, dtype=np.float64).reshape(-1, 2))
    angles = np.ascontiguousarray(np.asarray(angles, dtype=np.float64))
    if angles.ndim != 2 or angles.shape[0] != origins.shape[0]:
        raise ValueError(f"angles must be (B={origins.shape[0]}, R), got {angles.shape}")
    if not max_range > 0:
        raise ValueError(f"max_range must be > 0, got {max_range}")
    g = track.grid
    out = np.empty(angles.shape)
    parallel = numba_parallel() and angles.size >= _PARALLEL_MIN_RAYS
    kernel = _cast_parallel if parallel else _cast_serial
    kernel(track.walls, g.origin, g.cell, g.nx, g.ny, g.start, g.items, origins, angles,
           float(max_range), out)
    return out


def nearest_wall(track: Track, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance to and id of the nearest wall segment for each point.

    Args:
        track: the track.
        xy: (B, 2) points, metres.

    Returns:
        dist (B,) float64 metres, wall (B,) int64 wall ids (rows of ``track.walls``; use
        ``track.wall_index[wall]`` for the wall's number along the circuit).
    """
    xy = np.ascontiguousarray(np.asarray(xy, dtype=np.float64).reshape(-1, 2))
    g = track.grid
    out_d = np.empty(xy.shape[0])
    out_w = np.empty(xy.shape[0], dtype=np.int64)
    _nearest_batch(track.walls, g.origin, g.cell, g.nx, g.ny, g.start, g.items, xy, out_d, out_w)
    return out_d, out_w
