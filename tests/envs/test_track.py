"""Track geometry: building, projection onto the centre line, built-in and random tracks."""

from __future__ import annotations

import numpy as np
import pytest

from mixgail.envs.track import Track, _curvature, build_track
from mixgail.envs.tracks import SCALES, TRACK_NAMES, _self_clearance, make_track
from mixgail.errors import MixgailError


def straight(length: float = 10.0, half_width: float = 1.0) -> Track:
    """An open straight along +x from (0, 0) to (length, 0)."""
    pts = np.stack([np.linspace(0, length, 1001), np.zeros(1001)], axis=1)
    return build_track("straight", pts, half_width, closed=False, ds=0.1, panel_length=1.0,
                       start_s=0.5)


def circle(radius: float = 10.0, half_width: float = 1.0) -> Track:
    """A closed circle, counter-clockwise from (radius, 0)."""
    a = np.linspace(0, 2 * np.pi, 4000, endpoint=False)
    pts = radius * np.stack([np.cos(a), np.sin(a)], axis=1)
    return build_track("circle", pts, half_width, closed=True, ds=0.05, panel_length=1.0)


def test_straight_geometry():
    tr = straight()
    assert tr.length == pytest.approx(10.0)
    assert tr.s[0] == 0 and tr.s[-1] == pytest.approx(10.0)
    np.testing.assert_allclose(tr.tangent, np.tile([1.0, 0.0], (tr.centre.shape[0], 1)), atol=1e-12)
    np.testing.assert_allclose(tr.normal[:, 1], 1.0)  # left of +x is +y
    np.testing.assert_allclose(tr.left_edge[:, 1], 1.0)
    np.testing.assert_allclose(tr.right_edge[:, 1], -1.0)
    # Straight edges merge into one wall per 1 m panel, plus the start cap.
    assert (tr.wall_side == 1).sum() == 10 and (tr.wall_side == -1).sum() == 10
    assert (tr.wall_side == 0).sum() == 1
    left = tr.wall_side == 1
    np.testing.assert_array_equal(tr.wall_index[left], np.arange(10))
    for a, b in tr.walls[left]:  # every left wall lies on y = 1
        assert a[1] == pytest.approx(1.0) and b[1] == pytest.approx(1.0)


def test_projection_on_straight_signs_and_extrapolation():
    tr = straight()
    xy = np.array([[3.25, 0.4], [7.0, -0.7], [-0.5, 0.1], [10.6, 0.0]])
    s, lat, idx = tr.project(xy)
    np.testing.assert_allclose(s, [3.25, 7.0, -0.5, 10.6], atol=1e-12)
    np.testing.assert_allclose(lat, [0.4, -0.7, 0.1, 0.0], atol=1e-12)
    assert idx[0] == 32 and idx[2] == 0 and idx[3] == tr.num_segments - 1


def test_projection_on_circle_wraps_and_hint_matches_global():
    r = 10.0
    tr = circle(r)
    assert tr.length == pytest.approx(2 * np.pi * r, rel=1e-4)
    ang = np.array([0.3, 2.0, -0.01, np.pi - 1e-3])
    rad = np.array([r + 0.5, r - 0.8, r, r + 0.2])
    xy = np.stack([rad * np.cos(ang), rad * np.sin(ang)], axis=1)
    s, lat, idx = tr.project(xy)
    expected_s = np.mod(ang, 2 * np.pi) * r
    np.testing.assert_allclose(s, expected_s, atol=2e-3)
    # Counter-clockwise: the left is the inside, so outside points have lateral < 0.
    np.testing.assert_allclose(lat, r - rad, atol=1e-3)
    assert ((s >= 0) & (s < tr.length)).all()  # a point just before the start wraps
    # A hint from a nearby (or even a far) segment finds the same foot point.
    for hint in (idx, (idx + 7) % tr.num_segments, (idx + 300) % tr.num_segments):
        s2, lat2, idx2 = tr.project(xy, hint=hint)
        np.testing.assert_allclose(s2, s, atol=1e-9)
        np.testing.assert_allclose(lat2, lat, atol=1e-9)
        # The same foot point, possibly as the end of the previous segment (a tie).
        assert (np.abs(idx2 - idx) <= 1).all()


def test_point_and_heading_at():
    r = 10.0
    tr = circle(r)
    s = np.array([0.0, np.pi / 2 * r, tr.length + 1.0])
    p = tr.point_at(s)
    np.testing.assert_allclose(p[0], [r, 0], atol=1e-6)
    np.testing.assert_allclose(p[1], [0, r], atol=1e-3)
    np.testing.assert_allclose(p[2], tr.point_at(1.0)[0], atol=1e-9)  # wraps
    h = tr.heading_at(s)
    # The chord direction: half a segment's turn (ds / 2r = 0.0025 rad) past the tangent.
    err = np.angle(np.exp(1j * (h[:2] - [np.pi / 2, np.pi])))
    np.testing.assert_allclose(err, 0.0, atol=3e-3)
    # Open tracks extrapolate past the finish along the last segment.
    st = straight()
    np.testing.assert_allclose(st.point_at(12.0)[0], [12.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(st.half_width_at(np.array([3.3])), [1.0])


def test_project_point_round_trip_on_builtin_tracks():
    rng = np.random.default_rng(0)
    for name in ("corridor", "technical"):
        tr = make_track(name, scale="rc")
        s = rng.uniform(1.0, tr.length - 1.0, 300)
        s_back, lat, _ = tr.project(tr.point_at(s))
        np.testing.assert_allclose(s_back, s, atol=1e-9)
        np.testing.assert_allclose(lat, 0.0, atol=1e-9)


@pytest.mark.parametrize("scale", ["rc", "racing"])
@pytest.mark.parametrize("name", TRACK_NAMES)
def test_builtin_tracks_are_valid(name: str, scale: str):
    tr = make_track(name, seed=1, scale=scale)
    sc = SCALES[scale]
    assert tr.scale == scale and tr.name == name
    assert tr.length == pytest.approx(sc.lengths[name], rel=1e-3)
    np.testing.assert_allclose(tr.half_width, sc.half_width)
    assert tr.closed == (name != "corridor")
    assert _self_clearance(tr) >= 4.0  # distinct parts of the circuit keep apart
    # Numbered walls follow the circuit: non-decreasing along each side.
    for side in (1, -1):
        assert (np.diff(tr.wall_index[tr.wall_side == side]) >= 0).all()
    assert tr.wall_index.max() == int(np.floor((tr.length - 1e-9) / sc.panel_length))
    # Every array is frozen: a Track is immutable.
    with pytest.raises(ValueError):
        tr.centre[0, 0] = 1.0


def test_corridor_scales():
    rc, racing = make_track("corridor"), make_track("corridor", scale="racing")
    assert rc.scale == "rc" and 30 <= rc.length <= 100
    gap = 2 * rc.half_width[0]
    assert 1.0 <= gap <= 2.0  # walls ~1-2 m apart
    assert rc.start_s > 0 and not rc.closed
    assert racing.length == pytest.approx(800.0, rel=1e-3)
    assert make_track("oval").scale == "racing"
    assert 1000 <= make_track("oval").length <= 4000


def test_random_tracks_are_seeded_and_differ():
    a, b = make_track("random", seed=7, scale="rc"), make_track("random", seed=7, scale="rc")
    c = make_track("random", seed=8, scale="rc")
    np.testing.assert_array_equal(a.centre, b.centre)
    assert a.centre.shape != c.centre.shape or not np.allclose(a.centre, c.centre)
    for seed in range(10):
        tr = make_track("random", seed=seed, scale="rc")
        # The generator's guarantees: radius >= 2 half widths, parts kept apart.
        assert (_curvature(tr.centre, closed=True) * tr.half_width).max() <= 0.5
        assert _self_clearance(tr) >= 4.0


def test_unknown_names_and_bad_input():
    with pytest.raises(ValueError, match="known tracks: corridor, oval, technical, fast, random"):
        make_track("monza")
    with pytest.raises(MixgailError, match="unknown track scale"):
        make_track("oval", scale="huge")
    pts = np.stack([np.linspace(0, 10, 100), np.zeros(100)], axis=1)
    with pytest.raises(MixgailError, match="half_width"):
        build_track("x", pts, -1.0, closed=False, ds=0.1, panel_length=1.0)
    with pytest.raises(MixgailError, match="NaN"):
        build_track("x", np.where(pts == 0, np.nan, pts), 1.0, closed=False, ds=0.1,
                    panel_length=1.0)
    a = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    tight = 0.5 * np.stack([np.cos(a), np.sin(a)], axis=1)  # radius 0.5 < half width 1
    with pytest.raises(MixgailError, match="too tight"):
        build_track("x", tight, 1.0, closed=True, ds=0.01, panel_length=1.0)
