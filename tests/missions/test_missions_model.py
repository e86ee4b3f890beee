"""The mission model: field and mission checks, and its tangent plane against pymap3d."""

from __future__ import annotations

import math
import pickle
import subprocess
import sys

import numpy as np
import pymap3d
import pytest

from carnav_env.geodesy import TangentPlane
from carnav_env.missions import GeoPoint, Mission, MissionError, MissionGenerator, Waypoint

ORIGIN = (14.0360, 100.7280, 2.0)
MM = 1e-3


def square_mission(**kw) -> Mission:
    """Start at the origin, then 100 m east, then 100 m north of that."""
    return Mission.from_xy(ORIGIN, [(100.0, 0.0), (100.0, 100.0)], start_xy=(0.0, 0.0), **kw)


# -- fields -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"lat": 95.0}, "Waypoint.lat=95.0 is invalid: must be in [-90.0, 90.0]"),
        ({"lat": math.nan}, "Waypoint.lat=nan is invalid"),
        ({"lat": True}, "Waypoint.lat=True is invalid"),
        ({"lon": -180.5}, "Waypoint.lon=-180.5 is invalid: must be in [-180.0, 180.0]"),
        ({"height": math.inf}, "Waypoint.height=inf is invalid: must be a finite number"),
        ({"acceptance_radius": 0.0}, "Waypoint.acceptance_radius=0.0 is invalid: must be a finite"),
        ({"speed_limit": -1.0}, "Waypoint.speed_limit=-1.0 is invalid"),
        ({"name": 3}, "Waypoint.name=3 is invalid: must be a string"),
    ],
)
def test_waypoint_rejects_bad_fields_naming_them(fields, message):
    kw = {"lat": 14.0, "lon": 100.0} | fields
    with pytest.raises(ValueError) as e:
        Waypoint(**kw)
    assert message in str(e.value)


def test_waypoint_normalises_numbers_to_float():
    w = Waypoint(14, 100, 2, 3)
    assert (type(w.lat), type(w.lon), type(w.height), type(w.acceptance_radius)) == (float,) * 4
    assert w == Waypoint(14.0, 100.0, 2.0, 3.0)


# -- mission checks ---------------------------------------------------------------------


def test_empty_mission_is_refused():
    with pytest.raises(MissionError, match=r"^waypoints: no waypoints \(an empty route\)$"):
        Mission(())


def test_a_non_waypoint_is_named():
    with pytest.raises(MissionError) as e:
        Mission((Waypoint(14.0, 100.0), (14.001, 100.0)))
    assert e.value.item == "waypoints[1]" and e.value.waypoint == 1


def test_consecutive_waypoints_closer_than_their_radius_are_refused():
    # 2 m apart: refused with a 3 m radius on either of the two, accepted at exactly 2 m.
    pts = [(0.0, 0.0), (50.0, 0.0), (52.0, 0.0)]
    for radii in ([2.0, 3.0, 2.0], [2.0, 2.0, 3.0]):
        with pytest.raises(MissionError) as e:
            Mission.from_xy(ORIGIN, pts, acceptance_radius=radii)
        assert e.value.item == "waypoints[2]" and e.value.waypoint == 2
        assert "is 2.00 m from the waypoint before" in e.value.reason
        assert "acceptance radius 3 m" in e.value.reason
    Mission.from_xy(ORIGIN, pts, acceptance_radius=1.999)
    # non-consecutive waypoints may coincide (a loop back to the start)
    Mission.from_xy(ORIGIN, [(0.0, 0.0), (50.0, 0.0), (0.0, 0.0)])


def test_points_beyond_the_flat_map_limit_are_refused():
    with pytest.raises(MissionError, match=r"waypoints\[1\]: is 5\d{4} m from the tangent-plane"):
        Mission((Waypoint(14.0, 100.0), Waypoint(14.5, 100.0)))


def test_fence_must_contain_the_start_and_every_waypoint():
    fence = [(-20.0, -20.0), (150.0, -20.0), (150.0, 150.0), (-20.0, 150.0)]
    m = square_mission(fence_xy=fence)
    assert m.fence is not None and m.fence.clearance(*m.start_xy) == pytest.approx(20.0, abs=MM)
    with pytest.raises(MissionError) as e:
        Mission.from_xy(ORIGIN, [(100.0, 0.0)], start_xy=(-30.0, 0.0), fence_xy=fence)
    assert e.value.item == "geofence"
    assert e.value.reason.startswith("does not contain the start: it lies 10.00 m outside")
    with pytest.raises(MissionError) as e:
        Mission.from_xy(ORIGIN, [(100.0, 0.0), (100.0, 160.0)], fence_xy=fence)
    assert e.value.item == "waypoints[1]" and "outside the geofence (10.00 m beyond it)" in str(
        e.value
    )
    with pytest.raises(MissionError, match="does not contain the start \\(the first waypoint\\)"):
        Mission.from_xy(ORIGIN, [(-30.0, 0.0), (100.0, 0.0)], fence_xy=fence)


@pytest.mark.parametrize(
    ("fence", "item", "reason"),
    [
        ([(14.0, 100.0), (14.1, 100.0)], "geofence", "needs at least 3 vertices, got 2"),
        ([(14.0, 100.0), (95.0, 100.0), (14.1, 100.1)], "geofence[1]", "latitude 95.0 must be"),
        ([(14.0, 100.0), (14.1, math.nan), (14.1, 100.1)], "geofence[1]", "longitude nan must"),
        ([(14.0, 100.0), "x", (14.1, 100.1)], "geofence[1]", "must be a (lat, lon) pair"),
        (
            [(14.035, 100.727), (14.038, 100.730), (14.035, 100.730), (14.038, 100.727)],
            "geofence",
            "edges 0 and 2 cross",
        ),
    ],
)
def test_bad_fences_are_named(fence, item, reason):
    with pytest.raises(MissionError) as e:
        Mission((Waypoint(*ORIGIN[:2]), Waypoint(14.0365, 100.7285)), geofence=fence)
    assert e.value.item == item and reason in e.value.reason


def test_a_closed_fence_ring_is_stored_open():
    ring = [(14.035, 100.727), (14.035, 100.730), (14.038, 100.730), (14.035, 100.727)]
    m = Mission((Waypoint(14.0355, 100.7285),), geofence=ring)
    assert m.geofence == tuple(ring[:3])


def test_mission_is_frozen_hashable_and_replace_revalidates():
    m = square_mission()
    assert m == square_mission() and hash(m) == hash(square_mission())
    with pytest.raises(AttributeError):
        m.name = "x"  # type: ignore[misc]
    assert m.replace(name="renamed").name == "renamed"
    with pytest.raises(MissionError, match="no waypoints"):
        m.replace(waypoints=())
    with pytest.raises(ValueError, match="writeable|read-only"):
        m.waypoints_xy[0, 0] = 1.0


# -- the tangent plane ------------------------------------------------------------------


def test_known_answer_tangent_coordinates():
    # The paper-site test vectors (computed independently with pymap3d): ENU of A and B.
    m = Mission(
        (Waypoint(14.0361, 100.7281, 2.5), Waypoint(14.0369, 100.7289, 3.0)),
        origin=GeoPoint(*ORIGIN),
    )
    np.testing.assert_allclose(m.waypoints_xy, [[10.8017, 11.0640], [97.2151, 99.5759]], atol=MM)


@pytest.mark.parametrize("seed", range(8))
def test_waypoints_and_fence_match_pymap3d(seed):
    m = MissionGenerator(random_origin=True).sample(np.random.default_rng(seed))
    o = m.origin_point
    lat = np.array([w.lat for w in m.waypoints])
    lon = np.array([w.lon for w in m.waypoints])
    e, n, _ = pymap3d.geodetic2enu(lat, lon, o.height, o.lat, o.lon, o.height)
    np.testing.assert_allclose(m.waypoints_xy, np.column_stack([e, n]), atol=MM)
    flat, flon = np.array(m.geofence).T
    e, n, _ = pymap3d.geodetic2enu(flat, flon, o.height, o.lat, o.lon, o.height)
    np.testing.assert_allclose(m.fence_vertices_xy, np.column_stack([e, n]), atol=MM)
    # and back: tangent plane -> geodetic agrees with pymap3d's inverse (1 mm ~ 1e-8 deg)
    xy = m.waypoints_xy + np.random.default_rng(seed).normal(0, 50, m.waypoints_xy.shape)
    got_lat, got_lon, got_h = m.to_geodetic(xy, up=1.5)
    want = pymap3d.enu2geodetic(xy[:, 0], xy[:, 1], 1.5, o.lat, o.lon, o.height)
    np.testing.assert_allclose(got_lat, want[0], atol=1e-8)
    np.testing.assert_allclose(got_lon, want[1], atol=1e-8)
    np.testing.assert_allclose(got_h, want[2], atol=MM)
    np.testing.assert_allclose(m.to_xy(got_lat, got_lon, got_h), xy, atol=1e-6)


def test_waypoint_heights_enter_the_transform():
    # Heights move points by Δh·d/R horizontally; pymap3d agrees with each height used.
    w = [Waypoint(14.036, 100.728, 2.0), Waypoint(14.045, 100.737, 500.0)]
    m = Mission(tuple(w))
    e, n, _ = pymap3d.geodetic2enu(14.045, 100.737, 500.0, 14.036, 100.728, 2.0)
    np.testing.assert_allclose(m.waypoints_xy[1], [e, n], atol=MM)
    flat = Mission((w[0], Waypoint(14.045, 100.737)))
    shift = float(np.hypot(*(m.waypoints_xy[1] - flat.waypoints_xy[1])))
    assert 0.05 < shift < 0.15  # 498 m of height, 1.4 km from the origin: 498 * 1400 / 6.4e6


def test_plane_is_the_projects_tangent_plane():
    m = square_mission()
    assert isinstance(m.plane, TangentPlane) and m.plane.origin == ORIGIN
    w = m.waypoints[1]
    e, n, _ = m.plane.to_enu(w.lat, w.lon, ORIGIN[2])
    np.testing.assert_allclose((e, n), m.waypoints_xy[1], atol=1e-6)


def test_from_xy_reproduces_its_points_and_paths():
    m = square_mission(speed_limit=1.5, name="sq")
    np.testing.assert_allclose(m.waypoints_xy, [[100, 0], [100, 100]], atol=1e-6)
    np.testing.assert_allclose(m.start_xy, [0, 0], atol=1e-9)
    np.testing.assert_allclose(m.path_xy, [[0, 0], [100, 0], [100, 100]], atol=1e-6)
    np.testing.assert_allclose(m.leg_lengths, [100, 100], atol=1e-6)
    assert m.length == pytest.approx(200.0, abs=1e-6)
    assert m.initial_course == pytest.approx(0.0, abs=1e-8)
    assert list(m.speed_limits) == [1.5, 1.5] and list(m.acceptance_radii) == [2.0, 2.0]
    assert m.start is not None and m.origin == GeoPoint(*ORIGIN)
    # without a start, the path starts on the first waypoint and the origin is there
    m2 = Mission(m.waypoints)
    assert m2.origin_point.lat == m.waypoints[0].lat
    np.testing.assert_allclose(m2.start_xy, [0, 0], atol=1e-9)
    # north at the new origin, 100 m east, turns by the meridian convergence d·tan(φ)/R ≈ 4 µrad
    assert len(m2.path_xy) == 2 and m2.initial_course == pytest.approx(math.pi / 2, abs=1e-5)
    single = Mission((Waypoint(14.0, 100.0),))
    assert single.initial_course == 0.0 and list(single.speed_limits) == [math.inf]


def test_missions_pickle_with_their_cached_plane_and_fence():
    # Vector envs ship their arguments to worker processes.
    m = square_mission(fence_xy=[(-20.0, -20.0), (150.0, -20.0), (150.0, 150.0), (-20.0, 150.0)])
    assert m.fence is not None and m.plane is not None
    again = pickle.loads(pickle.dumps(m))
    assert again == m and again.fence.clearance(0.0, 0.0) == m.fence.clearance(0.0, 0.0)
    np.testing.assert_array_equal(again.waypoints_xy, m.waypoints_xy)


def test_importing_missions_stays_light():
    # The vehicle imports missions: no simulator, no plotting, and gpxpy only when a GPX is read
    # (numba itself loads scipy's top package, so only scipy's subpackages count).
    code = (
        "import sys\n"
        "import carnav_env.missions\n"
        "heavy = ('gpxpy', 'pymunk', 'matplotlib', 'torch', 'scipy.spatial', 'scipy.ndimage',"
        " 'scipy.stats', 'carnav_env.world', 'carnav_env.env', 'carnav_env.scenarios')\n"
        "print(sorted(m for m in sys.modules if m.startswith(heavy)))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"
