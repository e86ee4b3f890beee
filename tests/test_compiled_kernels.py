"""The compiled per-decision kernels equal the numpy/scipy formulations they replaced, exactly."""

import math

import numpy as np
import pytest
from scipy import ndimage

from carnav_env.observation import OBSTACLE_INDEX, OBSTACLE_SLOTS
from controllers.crop_obstacles import CropObstacles, label8
from controllers.potential_field import goal_fade
from controllers.route_geometry import point_at, project, tail_from
from controllers.speed_governor import speed_governor

RNG = np.random.default_rng(20261217)


def test_label8_numbers_components_like_scipy():
    for _ in range(500):
        shape = tuple(int(v) for v in RNG.integers(1, 70, size=2))
        mask = RNG.random(shape) < RNG.uniform(0.02, 0.7)
        labels, n = label8(mask)
        expected, n_expected = ndimage.label(mask, structure=np.ones((3, 3), bool))
        assert n == n_expected
        np.testing.assert_array_equal(labels, expected)


def governor_numpy(points, directions, cells, radii, body_radius, a_max, margin, eps):
    rel = cells[None, :, :] - points[:, None, :]
    d = np.hypot(rel[..., 0], rel[..., 1])
    closing = np.einsum("pkc,pc->pk", rel, directions) / np.maximum(d, 1e-12)
    room = np.maximum(d - radii[None, :] - body_radius - margin, eps)
    with np.errstate(divide="ignore"):
        limit = np.sqrt(2.0 * a_max * room) / np.abs(closing)
    forward, reverse = limit[closing > 0.0], limit[closing < 0.0]
    return (
        float(forward.min()) if forward.size else math.inf,
        float(reverse.min()) if reverse.size else math.inf,
    )


def test_speed_governor_equals_its_vectorised_form():
    for _ in range(300):
        k = int(RNG.integers(1, 40))
        points = RNG.normal(size=(2, 2))
        phi = RNG.uniform(-0.6, 0.6)
        directions = np.array([[math.cos(phi), math.sin(phi)], [math.cos(phi), 0.0]])
        cells = RNG.uniform(-6, 6, size=(k, 2))
        radii = RNG.uniform(0, 0.5, size=k)
        args = (points, directions, cells, radii, 0.7)
        got = speed_governor(*args, a_max=1.5, margin=0.3, eps=0.05)
        assert got == governor_numpy(*args, 1.5, 0.3, 0.05)
    assert speed_governor(points, directions, np.zeros((0, 2)), [], 0.7, a_max=1.5, margin=0.3) == (
        math.inf,
        math.inf,
    )


def test_goal_fade_equals_its_vectorised_form():
    for exponent in (1.0, 2.0, 3.0):
        for _ in range(100):
            f, u = RNG.normal(size=(10, 2)), RNG.uniform(0, 3, size=10)
            pts = RNG.uniform(-3, 3, size=(10, 2))
            goal = RNG.uniform(-3, 3, size=2)
            pts[0] = goal  # at the goal itself
            rel = pts - goal
            rho = np.hypot(rel[:, 0], rel[:, 1])
            inside = rho < 2.0
            scale = np.where(inside, (rho / 2.0) ** exponent, 1.0)
            with np.errstate(divide="ignore", invalid="ignore"):
                grad = np.where(
                    inside & (rho > 0), exponent * rho ** (exponent - 2.0) / 2.0**exponent, 0.0
                )
            expected = scale[:, None] * f - (u * grad)[:, None] * rel
            np.testing.assert_array_equal(goal_fade(f, u, pts, goal, 2.0, exponent), expected)


def route_numpy(points, s):
    seg = np.diff(points, axis=0)
    length = np.hypot(seg[:, 0], seg[:, 1])
    ends = np.cumsum(length)
    if s >= ends[-1]:
        return points[-1].copy(), len(points) - 1
    k = int(np.searchsorted(ends, s, side="right"))
    begin = ends[k] - length[k]
    t = (s - begin) / length[k] if length[k] > 0 else 0.0
    return points[k] + t * seg[k], k


def project_numpy(points, p, lo, hi):
    a, seg = points[:-1], np.diff(points, axis=0)
    length = np.hypot(seg[:, 0], seg[:, 1])
    begin = np.concatenate(([0.0], np.cumsum(length)[:-1]))
    t = ((p[0] - a[:, 0]) * seg[:, 0] + (p[1] - a[:, 1]) * seg[:, 1]) / np.maximum(
        length * length, 1e-18
    )
    arc = np.clip(begin + t * length, np.maximum(begin, lo), np.minimum(begin + length, hi))
    q = a + ((arc - begin) / np.maximum(length, 1e-18))[:, None] * seg
    ok = (begin <= hi) & (begin + length >= lo)
    d = np.where(ok, np.hypot(q[:, 0] - p[0], q[:, 1] - p[1]), np.inf)
    k = int(np.argmin(d))
    return float(arc[k]), float(d[k])


@pytest.mark.parametrize("n", [2, 3, 7, 40])
def test_route_geometry_equals_its_vectorised_form(n):
    for _ in range(100):
        pts = np.cumsum(RNG.normal(size=(n, 2)), axis=0)
        pts[1] = pts[0]  # a zero-length segment
        total = float(np.sum(np.hypot(*np.diff(pts, axis=0).T)))
        for s in (0.0, RNG.uniform(0, total), total, total + 1.0):
            q, k = route_numpy(pts, s)
            assert point_at(pts, s) == (q[0], q[1])
            np.testing.assert_array_equal(tail_from(pts, s), np.vstack([q, pts[k + 1 :]]))
        p = tuple(RNG.normal(size=2) * 3)
        lo = RNG.uniform(-1, total)
        assert project(pts, p, lo, lo + 4.0) == project_numpy(pts, p, lo, lo + 4.0)


def test_scan_points_and_clusters_equal_their_vectorised_form():
    from carnav_env.config import CarNavConfig
    from controllers.reference import PotentialFieldPolicy

    cfg = CarNavConfig()
    policy = PotentialFieldPolicy(cfg)
    cos_a, sin_a, mx, my, max_range = policy._beams
    crop = policy.crop_obstacles
    for _ in range(100):
        r = RNG.uniform(0.2, 1.3 * max_range, size=cfg.lidar.n_beams)
        r[RNG.random(r.size) < 0.1] = np.inf  # no echo
        hit = r < max_range
        expected = np.column_stack((mx + r[hit] * cos_a[hit], my + r[hit] * sin_a[hit]))
        points = policy.scan_points(r)
        np.testing.assert_array_equal(points, expected)
        pts, labels = crop.scan_clusters(points, 0.5)
        near = expected[expected[:, 0] ** 2 + expected[:, 1] ** 2 <= crop.reach * crop.reach]
        np.testing.assert_array_equal(pts, near)
        if len(near):
            step = np.hypot(*np.diff(near, axis=0).T)
            np.testing.assert_array_equal(labels, np.concatenate(([0], np.cumsum(step > 0.5))))


def with_tracks_numpy(co, cells, labels, obstacles, radii=None):
    """The formulation ``CropObstacles.with_tracks`` had before its per-label kernel."""
    cell = co.cell
    rows = np.asarray(obstacles, dtype=np.float64).reshape(OBSTACLE_SLOTS, -1)
    rows = rows[rows[:, OBSTACLE_INDEX["valid"]] > 0.5]
    n_lab = int(labels.max()) + 1 if labels.size else 0
    radii = [0.5 * cell] * n_lab if radii is None else [float(r) for r in radii[:n_lab]]
    velocities = [(0.0, 0.0)] * n_lab
    nearest = np.full(n_lab, np.inf)
    drop = np.zeros(n_lab, dtype=bool)
    disc_cells, disc_radii, disc_velocities = [], [], []
    for x, y, vx, vy, radius, _valid in rows:
        speed = math.hypot(vx, vy)
        v_obs = (vx, vy) if co.use_velocities else (0.0, 0.0)
        d = np.hypot(cells[:, 0] - x, cells[:, 1] - y)
        near = d <= radius + cell
        matched = np.unique(labels[near])
        for k in matched:
            dk = d[near][labels[near] == k].min()
            if dk < nearest[k]:
                nearest[k] = dk
                velocities[k] = v_obs
        if not co.track_obstacles:
            continue
        moving = speed >= co.moving_speed
        if moving:
            drop[matched] = True
        closing = co.max_speed + (speed if co.use_velocities else 0.0)
        reach = (
            co.rho_0
            + closing**2 / (2.0 * co.a_max)
            + radius
            + co.body_radius
            + co.half_wheelbase
            + 2.0 * co.jacobian_step
        )
        if (moving or matched.size == 0) and math.hypot(x, y) <= reach:
            disc_cells.append((x, y))
            disc_radii.append(radius)
            disc_velocities.append(v_obs)
    keep = ~drop[labels]
    cells, labels = cells[keep], labels[keep]
    if disc_cells:
        cells = np.vstack([cells, np.array(disc_cells)])
        labels = np.concatenate([labels, n_lab + np.arange(len(disc_cells))])
    return (
        cells,
        labels,
        np.array(radii + disc_radii, dtype=np.float64),
        np.array(velocities + disc_velocities, dtype=np.float64).reshape(-1, 2),
    )


@pytest.mark.parametrize(
    "use_velocities,track_obstacles", [(False, True), (True, False), (True, True)]
)
def test_tracks_with_crop_clusters_equal_their_vectorised_form(use_velocities, track_obstacles):
    co = CropObstacles(
        threshold=128,
        coords=(np.arange(64) + 0.5 - 32.0) * 0.5,
        reach=9.0,
        cell=0.5,
        rho_0=3.0,
        a_max=2.0,
        max_speed=2.0,
        body_radius=0.72,
        half_wheelbase=0.4,
        jacobian_step=0.01,
        use_velocities=use_velocities,
        track_obstacles=track_obstacles,
        moving_speed=0.3,
    )
    width = len(OBSTACLE_INDEX)
    for trial in range(400):
        k = int(RNG.integers(0, 60))
        cells = RNG.uniform(-8.0, 8.0, size=(k, 2))
        labels = np.sort(RNG.integers(0, max(1, k // 4), size=k)).astype(np.int64)
        obstacles = np.zeros((OBSTACLE_SLOTS, width))
        n = int(RNG.integers(0, OBSTACLE_SLOTS + 1))
        obstacles[:n, :2] = RNG.uniform(-10.0, 10.0, size=(n, 2))
        obstacles[:n, 2:4] = RNG.normal(0.0, 0.6, size=(n, 2)) * (RNG.random((n, 1)) < 0.6)
        obstacles[:n, 4] = RNG.uniform(0.2, 1.5, size=n)
        obstacles[:n, OBSTACLE_INDEX["valid"]] = RNG.random(n) < 0.8
        radii = RNG.uniform(0.0, 0.5, size=int(labels.max()) + 1 if k else 0)
        for r in (None, radii) if trial % 2 else (None,):
            got = co.with_tracks(cells, labels, obstacles.ravel(), r)
            expected = with_tracks_numpy(co, cells, labels, obstacles.ravel(), r)
            for a, b in zip(got, expected, strict=True):
                assert a.dtype == b.dtype and a.shape == b.shape
                np.testing.assert_array_equal(a, b)
