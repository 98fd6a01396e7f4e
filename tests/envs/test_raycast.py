"""Ray casting and nearest-wall queries against hand-computed geometry and brute force."""

from __future__ import annotations

import numpy as np
import pytest

from mixgail.envs.raycast import cast_rays, nearest_wall
from mixgail.envs.track import Track, build_track
from mixgail.envs.tracks import make_track


def corridor(length: float = 20.0, half_width: float = 0.75) -> Track:
    """A straight open corridor along +x: walls at y = +-half_width, a cap at x = 0."""
    pts = np.stack([np.linspace(0, length, 2001), np.zeros(2001)], axis=1)
    return build_track("corridor-test", pts, half_width, closed=False, ds=0.05,
                       panel_length=1.0, start_s=1.0)


def brute_force_rays(track: Track, origins: np.ndarray, angles: np.ndarray, rng: float) -> np.ndarray:
    """Every ray against every wall (the reference the grid must reproduce)."""
    a, b = track.walls[:, 0], track.walls[:, 1]
    e = b - a
    out = np.full(angles.shape, rng)
    for i, o in enumerate(origins):
        d = np.stack([np.cos(angles[i]), np.sin(angles[i])], axis=1)  # (R, 2)
        den = d[:, None, 0] * e[None, :, 1] - d[:, None, 1] * e[None, :, 0]
        w = a[None] - o
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (w[..., 0] * e[None, :, 1] - w[..., 1] * e[None, :, 0]) / den
            u = (w[..., 0] * d[:, None, 1] - w[..., 1] * d[:, None, 0]) / den
        hit = (den != 0) & (t >= 0) & (u >= 0) & (u <= 1)
        out[i] = np.minimum(np.where(hit, t, np.inf).min(axis=1), rng)
    return out


def test_car_in_the_middle_of_a_straight_corridor():
    w = 0.75
    tr = corridor(half_width=w)
    origin = np.array([[10.0, 0.0]])
    # Facing +x: left (+90 deg) and right (-90 deg) rays hit the walls at w; at +-30 deg from
    # the axis a ray reaches the wall after w / sin(30 deg) = 2 w; straight ahead the open
    # corridor is longer than the range.
    angles = np.array([[np.pi / 2, -np.pi / 2, np.pi / 6, -np.pi / 6, 0.0]])
    d = cast_rays(tr, origin, angles, max_range=5.0)
    np.testing.assert_allclose(d[0], [w, w, 2 * w, 2 * w, 5.0], rtol=1e-12)
    # Off-centre at y = 0.25: left wall 0.5 m away, right wall 1.0 m.
    d = cast_rays(tr, np.array([[10.0, 0.25]]), angles[:, :2], max_range=5.0)
    np.testing.assert_allclose(d[0], [0.5, 1.0], rtol=1e-12)


def test_ray_hits_a_known_wall_at_a_known_distance():
    tr = corridor()
    # The start cap is the wall x = 0, |y| <= 0.75. From (3, 0.2) looking back (-x) it is 3 m
    # away; at 10 deg off the axis the ray meets x = 0 after 3 / cos(10 deg), at
    # y = 0.2 + 3 tan(10 deg) = 0.729 < 0.75: still the cap.
    o = np.array([[3.0, 0.2]])
    a = np.deg2rad(10.0)
    d = cast_rays(tr, o, np.array([[np.pi, np.pi - a]]), max_range=10.0)
    np.testing.assert_allclose(d[0], [3.0, 3.0 / np.cos(a)], rtol=1e-12)
    # Out of range: the cap is 3 m away but the sensor reaches 2 m.
    assert cast_rays(tr, o, np.array([[np.pi]]), max_range=2.0)[0, 0] == 2.0


@pytest.mark.parametrize("name,scale,max_range", [("corridor", "rc", 5.0),
                                                   ("technical", "rc", 5.0),
                                                   ("fast", "racing", 200.0)])
def test_grid_traversal_matches_brute_force(name: str, scale: str, max_range: float):
    tr = make_track(name, scale=scale)
    rng = np.random.default_rng(0)
    s = rng.uniform(tr.start_s, tr.length, 150)
    lat = rng.uniform(-0.9, 0.9, 150) * tr.half_width_at(s)
    h = tr.heading_at(s)
    origins = tr.point_at(s) + lat[:, None] * np.stack([-np.sin(h), np.cos(h)], axis=1)
    angles = rng.uniform(-np.pi, np.pi, (150, 24))
    got = cast_rays(tr, origins, angles, max_range)
    np.testing.assert_allclose(got, brute_force_rays(tr, origins, angles, max_range),
                               rtol=1e-12, atol=1e-12)
    assert ((got > 0) & (got <= max_range)).all()


def test_nearest_wall_distance_and_number():
    tr = corridor()
    d, w = nearest_wall(tr, np.array([[3.5, 0.5], [7.2, -0.6], [0.3, 0.0]]))
    np.testing.assert_allclose(d, [0.25, 0.15, 0.3], rtol=1e-12)
    np.testing.assert_array_equal(tr.wall_side[w], [1, -1, 0])  # left, right, the cap
    np.testing.assert_array_equal(tr.wall_index[w], [3, 7, 0])  # panels of 1 m
    # Against brute force on a curvy track, including points outside the circuit.
    tr = make_track("technical", scale="rc")
    pts = np.random.default_rng(1).uniform(np.array(tr.bounds[:2]) - 3,
                                           np.array(tr.bounds[2:]) + 3, (500, 2))
    d, w = nearest_wall(tr, pts)
    a, b = tr.walls[:, 0], tr.walls[:, 1]
    v = b - a
    t = np.clip(((pts[:, None] - a) * v).sum(-1) / (v * v).sum(-1), 0, 1)
    ref = np.linalg.norm(pts[:, None] - (a + t[..., None] * v), axis=-1)
    np.testing.assert_allclose(d, ref.min(axis=1), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(ref[np.arange(500), w], d, rtol=1e-12, atol=1e-12)


def test_bad_arguments():
    tr = corridor()
    with pytest.raises(ValueError, match="angles must be"):
        cast_rays(tr, np.zeros((2, 2)), np.zeros((3, 4)), 1.0)
    with pytest.raises(ValueError, match="max_range"):
        cast_rays(tr, np.zeros((1, 2)), np.zeros((1, 4)), 0.0)
