"""Track geometry: centre line, drivable widths, numbered walls, arc length and projection.

A :class:`Track` is immutable and holds everything the simulators and sensors need, with the
acceleration structure for the wall queries (:class:`WallGrid`) precomputed once. The numba
kernels that project points onto the centre line live in this module; ray casting and
nearest-wall queries against the grid live in :mod:`mixgail.envs.raycast`.

Conventions (all arrays float64 unless noted):

* ``centre (N, 2)`` is sampled at (nearly) uniform arc-length spacing. Segment ``i`` joins
  point ``i`` to point ``i + 1``; a closed track has ``N`` segments (the last one closes the
  loop), an open one ``N - 1``.
* ``normal`` points to the *left* of the driving direction; ``lateral`` is signed, + left.
* Walls are short straight segments along both edges, merged where the edge is straight.
  ``wall_index`` numbers them along the circuit in panels of ``panel_length`` metres, as the
  paper's RC car experiment numbered its temporary walls: the left and right wall of a panel
  share a number, so "the nearest wall" measures how far along the circuit a car got.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from itertools import pairwise

import numba as nb
import numpy as np

from mixgail.errors import MixgailError

__all__ = ["Track", "WallGrid", "build_track"]


@dataclass(frozen=True, eq=False)
class WallGrid:
    """Uniform grid over the walls: cell ``c`` lists wall ids ``items[start[c]:start[c+1]]``.

    Cells are indexed ``c = iy * nx + ix`` with ``ix = floor((x - origin[0]) / cell)``.
    A wall is listed in every cell it touches, so ray traversal and nearest-wall searches only
    look at the walls near the path they explore.
    """

    origin: np.ndarray  # (2,) lower-left corner of cell (0, 0)
    cell: float  # cell side, metres
    nx: int
    ny: int
    start: np.ndarray  # (nx * ny + 1,) int64 offsets into items
    items: np.ndarray  # (K,) int64 wall ids


@dataclass(frozen=True, eq=False)
class Track:
    """An immutable circuit: centre line, widths, edges, numbered walls and a wall grid.

    Build one with :func:`build_track` (or :func:`mixgail.envs.tracks.make_track`); the
    constructor does not validate its inputs. ``eq=False`` keeps identity hashing, so tracks
    can key caches (the renderer caches each track's background).
    """

    name: str
    closed: bool
    centre: np.ndarray  # (N, 2)
    half_width: np.ndarray  # (N,) drivable half width at each centre point
    s: np.ndarray  # (N,) arc length of each centre point, s[0] = 0
    length: float  # total arc length (a closed track includes the closing segment)
    tangent: np.ndarray  # (N, 2) unit
    normal: np.ndarray  # (N, 2) unit, pointing left
    left_edge: np.ndarray  # (N, 2)
    right_edge: np.ndarray  # (N, 2)
    walls: np.ndarray  # (M, 2, 2) segments [[ax, ay], [bx, by]]
    wall_index: np.ndarray  # (M,) int64 panel number along the circuit
    wall_side: np.ndarray  # (M,) int8: +1 left wall, -1 right wall, 0 end cap
    grid: WallGrid
    start_s: float = 0.0  # arc length where cars start (> 0 on open tracks: room behind)
    panel_length: float = 1.0  # wall numbering step, metres
    scale: str = "custom"  # "rc", "racing" or "custom"
    seed: int | None = None  # the seed of a procedural track
    # Per-segment data used by the kernels (S = N if closed else N - 1).
    seg_vec: np.ndarray = field(repr=False, default=None)  # (S, 2) b - a
    seg_len: np.ndarray = field(repr=False, default=None)  # (S,)

    # ------------------------------------------------------------------ queries
    @property
    def num_segments(self) -> int:
        """Number of centre-line segments (N if closed, N - 1 if open)."""
        return int(self.seg_len.shape[0])

    @property
    def end_s(self) -> float:
        """Arc length of the finish: the end of an open track, one full lap on a closed one."""
        return float(self.length)

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of the walls and edges."""
        pts = np.concatenate([self.left_edge, self.right_edge, self.walls.reshape(-1, 2)])
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])

    def project(
        self, xy: np.ndarray, hint: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Project points onto the centre line.

        Args:
            xy: (B, 2) points.
            hint: (B,) int segment index of a previous projection (fast local search), or
                None for a global search. A negative entry means "search globally" for that
                point.

        Returns:
            s (B,) arc length of the foot point (closed: in [0, length); open: extrapolated
            below 0 / above ``length`` for points before the start / past the end),
            lateral (B,) signed distance (+ left), idx (B,) int64 segment index.
        """
        xy = np.ascontiguousarray(np.asarray(xy, dtype=np.float64).reshape(-1, 2))
        b = xy.shape[0]
        if hint is None:
            h = np.full(b, -1, dtype=np.int64)
        else:
            h = np.ascontiguousarray(np.asarray(hint, dtype=np.int64).reshape(b))
        out_s = np.empty(b)
        out_lat = np.empty(b)
        out_idx = np.empty(b, dtype=np.int64)
        project_batch(
            self.centre, self.seg_vec, self.seg_len, self.s, self.closed, xy, h,
            out_s, out_lat, out_idx,
        )
        return out_s, out_lat, out_idx

    def _locate(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Segment index and (possibly extrapolated) arc offset into it for arc lengths s."""
        s = np.asarray(s, dtype=np.float64)
        if self.closed:
            s = np.mod(s, self.length)
        i = np.searchsorted(self.s, s, side="right") - 1
        i = np.clip(i, 0, self.num_segments - 1)
        return i, s - self.s[i]

    def point_at(self, s: np.ndarray | float) -> np.ndarray:
        """(B, 2) centre-line points at arc lengths ``s`` (B,).

        Closed tracks wrap ``s`` modulo ``length``; open tracks extrapolate along the first /
        last segment, so a look-ahead past the finish keeps pointing straight on.
        """
        i, ds = self._locate(np.atleast_1d(s))
        return self.centre[i] + (ds / self.seg_len[i])[:, None] * self.seg_vec[i]

    def heading_at(self, s: np.ndarray | float) -> np.ndarray:
        """(B,) direction of the centre line (radians, world frame) at arc lengths ``s``."""
        i, _ = self._locate(np.atleast_1d(s))
        v = self.seg_vec[i]
        return np.arctan2(v[:, 1], v[:, 0])

    def half_width_at(self, s: np.ndarray | float) -> np.ndarray:
        """(B,) drivable half width at arc lengths ``s`` (linear between centre points)."""
        i, ds = self._locate(np.atleast_1d(s))
        j = (i + 1) % self.centre.shape[0]
        t = np.clip(ds / self.seg_len[i], 0.0, 1.0)
        return (1.0 - t) * self.half_width[i] + t * self.half_width[j]


# ---------------------------------------------------------------------- kernels
@nb.njit(cache=True, inline="always")
def _segment_foot(centre, seg_vec, seg_len, closed, k, px, py):
    """Foot point parameter t and squared distance from (px, py) to segment ``k``.

    ``k`` may run past the ends on a closed track (it wraps). On an open track t is clamped
    to [0, 1] except before the first and past the last segment, which extrapolate so that
    points behind the start or past the finish get s < 0 or s > length.
    """
    n_seg = seg_len.shape[0]
    i = k % n_seg if closed else k
    vx = seg_vec[i, 0]
    vy = seg_vec[i, 1]
    ln = seg_len[i]
    t = ((px - centre[i, 0]) * vx + (py - centre[i, 1]) * vy) / (ln * ln)
    if t < 0.0 and (closed or i > 0):
        t = 0.0
    elif t > 1.0 and (closed or i < n_seg - 1):
        t = 1.0
    dx = px - (centre[i, 0] + t * vx)
    dy = py - (centre[i, 1] + t * vy)
    return t, dx * dx + dy * dy


@nb.njit(cache=True)
def project_point(centre, seg_vec, seg_len, s_pts, closed, px, py, hint):
    """Project one point onto the centre line; returns (s, lateral, idx).

    With ``hint >= 0`` it searches a small window of segments around ``hint`` and keeps
    walking while the best segment sits on the window edge (a car moves a few segments per
    step at most); otherwise it checks every segment.
    """
    n_seg = seg_len.shape[0]
    window = 4
    if hint < 0 or hint >= n_seg:
        lo = 0
        hi = n_seg - 1
    else:
        lo = hint - window
        hi = hint + window
        if closed:
            if hi - lo + 1 > n_seg:
                lo = 0
                hi = n_seg - 1
        else:
            lo = max(lo, 0)
            hi = min(hi, n_seg - 1)
    best_k = lo
    best_t = 0.0
    best_d = np.inf
    for k in range(lo, hi + 1):
        t, d = _segment_foot(centre, seg_vec, seg_len, closed, k, px, py)
        if d < best_d:
            best_d, best_k, best_t = d, k, t
    # Keep walking while a window edge wins (the car moved further than the window).
    while best_k == hi and (hi < n_seg - 1 if not closed else hi - lo + 1 < n_seg):
        hi += 1
        t, d = _segment_foot(centre, seg_vec, seg_len, closed, hi, px, py)
        if d < best_d:
            best_d, best_k, best_t = d, hi, t
    while best_k == lo and (lo > 0 if not closed else hi - lo + 1 < n_seg):
        lo -= 1
        t, d = _segment_foot(centre, seg_vec, seg_len, closed, lo, px, py)
        if d < best_d:
            best_d, best_k, best_t = d, lo, t
    i = best_k % n_seg if closed else best_k
    vx = seg_vec[i, 0]
    vy = seg_vec[i, 1]
    ln = seg_len[i]
    s = s_pts[i] + best_t * ln
    if closed:
        length = s_pts[n_seg - 1] + seg_len[n_seg - 1]
        if s >= length:
            s -= length
        elif s < 0.0:
            s += length
    # Signed distance: + when the point is left of the segment direction.
    cross = vx * (py - centre[i, 1]) - vy * (px - centre[i, 0])
    lat = np.sqrt(best_d)
    if cross < 0.0:
        lat = -lat
    return s, lat, i


@nb.njit(cache=True)
def project_batch(centre, seg_vec, seg_len, s_pts, closed, xy, hint, out_s, out_lat, out_idx):
    """Batched :func:`project_point` over (B, 2) points, writing into the out arrays."""
    for b in range(xy.shape[0]):
        s, lat, i = project_point(
            centre, seg_vec, seg_len, s_pts, closed, xy[b, 0], xy[b, 1], hint[b]
        )
        out_s[b] = s
        out_lat[b] = lat
        out_idx[b] = i


# --------------------------------------------------------------------- building
def _resample(points: np.ndarray, closed: bool, ds: float) -> np.ndarray:
    """Resample a polyline at uniform arc-length spacing close to ``ds``."""
    pts = points if not closed else np.vstack([points, points[:1]])
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    keep = np.concatenate([[True], seg > 1e-12])  # drop duplicate points
    pts = pts[keep]
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    total = cum[-1]
    n = max(round(total / ds), 3)
    if closed:
        targets = np.linspace(0.0, total, n, endpoint=False)
    else:
        targets = np.linspace(0.0, total, n + 1)
    x = np.interp(targets, cum, pts[:, 0])
    y = np.interp(targets, cum, pts[:, 1])
    return np.stack([x, y], axis=1)


def _point_tangents(centre: np.ndarray, closed: bool) -> np.ndarray:
    """Unit tangents at points: central differences (one-sided at open ends)."""
    if closed:
        d = np.roll(centre, -1, axis=0) - np.roll(centre, 1, axis=0)
    else:
        d = np.empty_like(centre)
        d[1:-1] = centre[2:] - centre[:-2]
        d[0] = centre[1] - centre[0]
        d[-1] = centre[-1] - centre[-2]
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def _curvature(centre: np.ndarray, closed: bool) -> np.ndarray:
    """Unsigned curvature at each point from the circle through three neighbours."""
    if closed:
        a, b, c = np.roll(centre, 1, axis=0), centre, np.roll(centre, -1, axis=0)
    else:
        a, b, c = centre[:-2], centre[1:-1], centre[2:]
    ab, bc, ca = (np.linalg.norm(b - a, axis=1), np.linalg.norm(c - b, axis=1),
                  np.linalg.norm(a - c, axis=1))
    cross = np.abs((b - a)[:, 0] * (c - a)[:, 1] - (b - a)[:, 1] * (c - a)[:, 0])
    k = 2.0 * cross / np.maximum(ab * bc * ca, 1e-300)
    if not closed:
        k = np.concatenate([[k[0] if k.size else 0.0], k, [k[-1] if k.size else 0.0]])
    return k


def _simplify_edge(edge: np.ndarray, panel: np.ndarray, closed: bool, tol: float) -> list[int]:
    """Indices of edge points kept as wall vertices.

    Greedy: extend each wall from its first vertex while every skipped point stays within
    ``tol`` of the chord and the wall stays inside one numbering panel. Straights collapse to
    one wall per panel; curves keep enough vertices to stay within ``tol`` of the edge.
    """
    n = edge.shape[0]
    pts = np.vstack([edge, edge[:1]]) if closed else edge
    last = pts.shape[0] - 1
    keep = [0]
    i = 0
    while i < last:
        # Edge segment k (point k -> k + 1) belongs to panel[k]; a wall i -> j covers the
        # segments i .. j - 1, so it may grow to j + 1 while panel[j] is still panel[i].
        j = i + 1
        while j + 1 <= last and panel[j] == panel[i]:
            a, v = pts[i], pts[j + 1] - pts[i]
            mid = pts[i + 1 : j + 1] - a
            dev = np.abs(mid[:, 0] * v[1] - mid[:, 1] * v[0]) / np.hypot(v[0], v[1])
            if dev.max() > tol:
                break
            j += 1
        keep.append(j)
        i = j
    if closed:
        keep[-1] = n  # the closing vertex is point 0 again
    return keep


def _build_grid(walls: np.ndarray, cell: float) -> WallGrid:
    """Bin walls into a uniform grid; a wall goes in every cell its segment touches."""
    pts = walls.reshape(-1, 2)
    origin = pts.min(axis=0) - cell
    span = pts.max(axis=0) + cell - origin
    nx, ny = int(np.ceil(span[0] / cell)) + 1, int(np.ceil(span[1] / cell)) + 1
    cells: list[np.ndarray] = []
    ids: list[np.ndarray] = []
    half_diag = 0.5 * np.sqrt(2.0) * cell * (1.0 + 1e-9)
    for m, (a, b) in enumerate(walls):
        lo = np.floor((np.minimum(a, b) - origin) / cell).astype(int)
        hi = np.floor((np.maximum(a, b) - origin) / cell).astype(int)
        ix, iy = np.meshgrid(np.arange(lo[0], hi[0] + 1), np.arange(lo[1], hi[1] + 1))
        ix, iy = ix.ravel(), iy.ravel()
        centre = origin + (np.stack([ix, iy], axis=1) + 0.5) * cell
        # Keep cells whose circumscribed circle meets the segment (conservative, cheap).
        v = b - a
        t = np.clip(((centre - a) @ v) / max(v @ v, 1e-300), 0.0, 1.0)
        d = np.linalg.norm(centre - (a + t[:, None] * v), axis=1)
        sel = d <= half_diag
        cells.append(iy[sel] * nx + ix[sel])
        ids.append(np.full(int(sel.sum()), m, dtype=np.int64))
    cell_ids = np.concatenate(cells)
    wall_ids = np.concatenate(ids)
    order = np.argsort(cell_ids, kind="stable")
    counts = np.bincount(cell_ids, minlength=nx * ny)
    start = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    return WallGrid(
        origin=_frozen(origin), cell=float(cell), nx=nx, ny=ny, start=_frozen(start),
        items=_frozen(wall_ids[order]),
    )


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


def build_track(
    name: str,
    centre: np.ndarray,
    half_width: float | np.ndarray,
    *,
    closed: bool,
    ds: float,
    panel_length: float,
    start_s: float = 0.0,
    wall_tolerance: float | None = None,
    grid_cell: float | None = None,
    scale: str = "custom",
    seed: int | None = None,
    max_curvature_width: float = 0.95,
) -> Track:
    """Build a :class:`Track` from a centre polyline.

    Args:
        name: the track's name.
        centre: (P, 2) centre polyline, metres, sampled more densely than ``ds`` (it is
            resampled linearly at ``ds``; a coarse input would put kinks at its vertices).
        half_width: drivable half width, a scalar or (P,) per input point.
        closed: whether the last point connects back to the first.
        ds: centre-line sample spacing, metres.
        panel_length: wall numbering step along the circuit, metres.
        start_s: where cars start; on an open track the start end gets a cap wall, so leave
            room for the car behind the start.
        wall_tolerance: how far a merged wall may deviate from the exact edge (default
            ``ds / 20``).
        grid_cell: wall grid cell side (default: the mean half width).
        scale, seed: recorded on the track.
        max_curvature_width: reject curves tighter than this (curvature * half width); at 1
            the inner edge would fold onto itself.

    Raises:
        MixgailError: on degenerate input or a curve too tight for the width.
    """
    centre_in = np.asarray(centre, dtype=np.float64)
    if centre_in.ndim != 2 or centre_in.shape[1] != 2 or centre_in.shape[0] < 3:
        raise MixgailError(f"track {name!r}: centre must be (P >= 3, 2), got {centre_in.shape}")
    if not np.isfinite(centre_in).all():
        raise MixgailError(f"track {name!r}: centre has NaN or inf")
    if ds <= 0 or panel_length <= 0:
        raise MixgailError(f"track {name!r}: ds and panel_length must be > 0")
    pts = _resample(centre_in, closed, ds)
    n = pts.shape[0]
    hw_in = np.broadcast_to(np.asarray(half_width, dtype=np.float64), (centre_in.shape[0],))
    if not (np.isfinite(hw_in).all() and (hw_in > 0).all()):
        raise MixgailError(f"track {name!r}: half_width must be finite and > 0")
    # Carry per-point widths over to the resampled points by nearest arc fraction.
    frac_in = np.linspace(0.0, 1.0, centre_in.shape[0])
    frac_out = np.linspace(0.0, 1.0, n)
    hw = np.interp(frac_out, frac_in, hw_in)

    seg_vec = (np.roll(pts, -1, axis=0) - pts) if closed else np.diff(pts, axis=0)
    seg_len = np.linalg.norm(seg_vec, axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg_len)])[:n]
    length = float(seg_len.sum())
    if not 0.0 <= start_s < length:
        raise MixgailError(f"track {name!r}: start_s={start_s} outside [0, {length:.3f})")

    kappa = _curvature(pts, closed)
    worst = float(np.max(kappa * hw))
    if worst >= max_curvature_width:
        raise MixgailError(
            f"track {name!r}: a curve is too tight for its width "
            f"(curvature * half width = {worst:.2f} >= {max_curvature_width})"
        )
    tangent = _point_tangents(pts, closed)
    normal = np.stack([-tangent[:, 1], tangent[:, 0]], axis=1)
    left = pts + hw[:, None] * normal
    right = pts - hw[:, None] * normal

    panel = np.floor(s / panel_length).astype(np.int64)
    tol = ds / 20.0 if wall_tolerance is None else float(wall_tolerance)
    walls, index, side = [], [], []
    for edge, sign in ((left, 1), (right, -1)):
        keep = _simplify_edge(edge, panel, closed, tol)
        ring = np.vstack([edge, edge[:1]]) if closed else edge
        for a, b in pairwise(keep):
            walls.append((ring[a], ring[b]))
            index.append(panel[a % n])
            side.append(sign)
    if not closed:
        # Cap the start so a car cannot leave backwards; the finish stays open.
        walls.append((left[0], right[0]))
        index.append(0)
        side.append(0)
    walls_arr = np.asarray(walls, dtype=np.float64).reshape(-1, 2, 2)
    grid = _build_grid(walls_arr, float(np.mean(hw)) if grid_cell is None else float(grid_cell))
    return Track(
        name=name, closed=bool(closed), centre=_frozen(pts), half_width=_frozen(hw),
        s=_frozen(s), length=length, tangent=_frozen(tangent), normal=_frozen(normal),
        left_edge=_frozen(left), right_edge=_frozen(right), walls=_frozen(walls_arr),
        wall_index=_frozen(np.asarray(index, dtype=np.int64)),
        wall_side=_frozen(np.asarray(side, dtype=np.int8)), grid=grid,
        start_s=float(start_s), panel_length=float(panel_length), scale=scale, seed=seed,
        seg_vec=_frozen(seg_vec), seg_len=_frozen(seg_len),
    )
