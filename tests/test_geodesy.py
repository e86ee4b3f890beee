"""Geodesy (Eqns 1-2) against pymap3d and the docs/ALGORITHMS.md §1.5 test vectors."""

from __future__ import annotations

import math

import numpy as np
import pymap3d
import pytest

from carnav_env.geodesy import (
    MAX_TANGENT_DISTANCE,
    WGS84_E,
    WGS84_E2,
    TangentPlane,
    ecef_to_geodetic,
    ecef_to_tangent,
    geodetic_to_ecef,
    geodetic_to_tangent,
    tangent_rotation,
    tangent_to_ecef,
    tangent_to_geodetic,
)

ORIGIN = (14.0360, 100.7280, 2.0)
# docs/ALGORITHMS.md §1.5 (pymap3d 3.2.0 and scipy, computed independently of this code).
VECTORS = {
    "origin": ((14.0360, 100.7280, 2.0), (-1152049.2434, 6080758.4895, 1536846.7193), (0, 0, 0)),
    "A": (
        (14.0361, 100.7281, 2.5),
        (-1152059.4471, 6080754.3189, 1536857.5742),
        (11.0640, 10.8017, -0.5000),
    ),
    "B": (
        (14.0369, 100.7289, 3.0),
        (-1152140.4442, 6080717.6168, 1536943.5643),
        (99.5759, 97.2151, -0.9985),
    ),
}
MM = 1e-3
M_PER_DEG = 111_320.0  # upper bound of metres per degree of latitude or longitude


@pytest.fixture(scope="module")
def points():
    rng = np.random.default_rng(20261212)
    n = 4000
    lat = rng.uniform(-90.0, 90.0, n)
    lat[:4] = [90.0, -90.0, 0.0, 89.999999]
    lon = rng.uniform(-180.0, 180.0, n)
    h = rng.uniform(-1000.0, 20_000.0, n)
    return lat, lon, h


def test_constants_match_the_paper():
    assert WGS84_E2 == pytest.approx(6.69437999014e-3, abs=1e-14)
    assert WGS84_E == pytest.approx(0.0818191908, abs=1e-10)
    assert round(WGS84_E, 8) == 0.08181919  # the paper's rounded value


def test_geodetic_to_ecef_matches_pymap3d(points):
    lat, lon, h = points
    ours = geodetic_to_ecef(lat, lon, h)
    ref = np.stack(pymap3d.geodetic2ecef(lat, lon, h), axis=-1)
    assert ours.shape == (lat.size, 3)
    assert np.max(np.abs(ours - ref)) < MM


def test_ecef_to_geodetic_matches_pymap3d(points):
    lat, lon, h = points
    xyz = np.stack(pymap3d.geodetic2ecef(lat, lon, h), axis=-1)
    la, lo, hh = ecef_to_geodetic(xyz)
    rla, rlo, rh = pymap3d.ecef2geodetic(xyz[:, 0], xyz[:, 1], xyz[:, 2])
    assert np.max(np.abs(la - rla)) * M_PER_DEG < MM
    # Longitude is undefined at the poles; compare the east-west arc elsewhere.
    dlon = (lo - rlo + 180.0) % 360.0 - 180.0
    arc = np.abs(dlon) * M_PER_DEG * np.cos(np.radians(rla))
    assert np.max(arc) < MM
    assert np.max(np.abs(hh - rh)) < MM


def test_ecef_to_geodetic_round_trip_far_from_the_surface():
    # Satellite altitudes, where pymap3d itself drifts by millimetres; the round
    # trip through our own forward transform (checked above) must stay exact.
    rng = np.random.default_rng(1)
    lat, lon = rng.uniform(-90, 90, 500), rng.uniform(-180, 180, 500)
    h = rng.uniform(1e5, 3e7, 500)
    la, _, hh = ecef_to_geodetic(geodetic_to_ecef(lat, lon, h))
    assert np.max(np.abs(la - lat)) * M_PER_DEG < MM
    assert np.max(np.abs(hh - h)) < MM


@pytest.mark.parametrize("frame", ["ned", "enu"])
def test_tangent_transforms_match_pymap3d(frame):
    rng = np.random.default_rng(7)
    n = 3000
    lat0, lon0, h0 = rng.uniform(-85, 85, n), rng.uniform(-180, 180, n), rng.uniform(-100, 3000, n)
    lat = lat0 + rng.uniform(-0.5, 0.5, n)
    lon = lon0 + rng.uniform(-0.5, 0.5, n)
    h = h0 + rng.uniform(-50, 500, n)
    fwd = pymap3d.geodetic2ned if frame == "ned" else pymap3d.geodetic2enu
    for i in range(0, n, 300):  # origin is a scalar argument: loop over a few origins
        sl = slice(i, i + 300)
        ours = geodetic_to_tangent(lat[sl], lon[sl], h[sl], lat0[i], lon0[i], h0[i], frame)
        ref = np.stack(fwd(lat[sl], lon[sl], h[sl], lat0[i], lon0[i], h0[i]), axis=-1)
        assert np.max(np.abs(ours - ref)) < MM
        xyz = geodetic_to_ecef(lat[sl], lon[sl], h[sl])
        assert np.allclose(ecef_to_tangent(xyz, lat0[i], lon0[i], h0[i], frame), ours, atol=1e-6)
        back = tangent_to_ecef(ours, lat0[i], lon0[i], h0[i], frame)
        assert np.max(np.abs(back - xyz)) < MM
        la, lo, hh = tangent_to_geodetic(ours, lat0[i], lon0[i], h0[i], frame)
        assert np.max(np.abs(la - lat[sl])) * M_PER_DEG < MM
        dlon = (lo - lon[sl] + 180.0) % 360.0 - 180.0  # lon wraps at ±180
        assert np.max(np.abs(dlon)) * M_PER_DEG < MM
        assert np.max(np.abs(hh - h[sl])) < MM


@pytest.mark.parametrize("name", sorted(VECTORS))
def test_algorithms_test_vectors(name):
    geo, ecef, ned = VECTORS[name]
    assert np.allclose(geodetic_to_ecef(*geo), ecef, atol=MM, rtol=0)
    assert np.allclose(geodetic_to_tangent(*geo, *ORIGIN, frame="ned"), ned, atol=MM, rtol=0)
    enu = (ned[1], ned[0], -ned[2])
    assert np.allclose(geodetic_to_tangent(*geo, *ORIGIN, frame="enu"), enu, atol=MM, rtol=0)
    assert np.allclose(TangentPlane(*ORIGIN).to_enu(*geo), enu, atol=MM, rtol=0)


def test_rotation_rows_are_the_local_axes():
    lat0, lon0 = 14.036, 100.728
    ned = tangent_rotation(lat0, lon0, "ned")
    enu = tangent_rotation(lat0, lon0, "enu")
    assert np.allclose(ned @ ned.T, np.eye(3), atol=1e-15)
    assert np.linalg.det(ned) == pytest.approx(1.0)
    assert np.linalg.det(enu) == pytest.approx(1.0)
    assert np.allclose(enu, [ned[1], ned[0], -ned[2]])
    # "Up" is the ellipsoid normal: the direction of increasing height at the origin.
    up = geodetic_to_ecef(lat0, lon0, 1.0) - geodetic_to_ecef(lat0, lon0, 0.0)
    assert np.allclose(enu[2], up, atol=1e-9)
    # North points towards increasing latitude.
    north = geodetic_to_ecef(lat0 + 1e-6, lon0, 0.0) - geodetic_to_ecef(lat0, lon0, 0.0)
    assert np.allclose(ned[0], north / np.linalg.norm(north), atol=1e-6)


def test_tangent_plane_scalar_path_agrees_with_vectorised():
    plane = TangentPlane(*ORIGIN)
    rng = np.random.default_rng(3)
    radius, bearing = rng.uniform(0, 49_000, 300), rng.uniform(-np.pi, np.pi, 300)
    e, n = radius * np.cos(bearing), radius * np.sin(bearing)
    u = rng.uniform(-400, 400, 300)
    lat, lon, h = tangent_to_geodetic(np.stack([e, n, u], -1), *ORIGIN, frame="enu")
    for k in range(300):
        got = plane.to_enu(lat[k], lon[k], h[k])
        assert np.allclose(got, (e[k], n[k], u[k]), atol=1e-6, rtol=0)
        la, lo, hh = plane.from_enu(e[k], n[k], u[k])
        assert abs(la - lat[k]) * M_PER_DEG < 1e-6
        assert abs(lo - lon[k]) * M_PER_DEG < 1e-6
        assert abs(hh - h[k]) < 1e-6


@pytest.mark.parametrize("lat", [90.5, -91.0, math.nan, math.inf])
def test_latitudes_outside_range_are_rejected(lat):
    with pytest.raises(ValueError, match="lat"):
        geodetic_to_ecef(lat, 100.0, 0.0)
    with pytest.raises(ValueError, match="lat"):
        geodetic_to_tangent([14.0, lat], 100.0, 0.0, *ORIGIN)
    with pytest.raises(ValueError, match="lat"):
        TangentPlane(*ORIGIN).to_enu(lat, 100.728, 2.0)


def test_other_bad_inputs_are_rejected():
    with pytest.raises(ValueError, match="frame"):
        geodetic_to_tangent(14.0, 100.0, 0.0, *ORIGIN, frame="nwu")
    with pytest.raises(ValueError, match="shape"):
        ecef_to_geodetic([1.0, 2.0])
    with pytest.raises(ValueError, match="finite"):
        ecef_to_tangent([[np.nan, 0.0, 0.0]], *ORIGIN)
    with pytest.raises(ValueError, match="lon_deg"):
        geodetic_to_ecef(14.0, np.inf, 0.0)
    with pytest.raises(ValueError, match="origin_lat_deg"):
        TangentPlane(90.0, 0.0, 0.0)


def test_tangent_plane_refuses_points_beyond_50_km():
    plane = TangentPlane(*ORIGIN)
    assert MAX_TANGENT_DISTANCE == 50_000.0
    lat, lon, h = plane.from_enu(35_000.0, 35_000.0, 0.0)  # 49.5 km: accepted
    assert np.allclose(plane.to_enu(lat, lon, h), (35_000.0, 35_000.0, 0.0), atol=1e-6)
    with pytest.raises(ValueError, match="50000 m"):
        plane.from_enu(40_000.0, 40_000.0, 0.0)
    far = tangent_to_geodetic([0.0, 60_000.0, 0.0], *ORIGIN, frame="enu")
    with pytest.raises(ValueError, match="max_distance"):
        plane.to_enu(float(far[0]), float(far[1]), float(far[2]))
    with pytest.raises(ValueError, match="max_distance"):
        plane.from_enu(math.nan, 0.0, 0.0)
