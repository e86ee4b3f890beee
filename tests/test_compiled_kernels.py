"""The compiled per-decision kernels equal the numpy/scipy formulations they replaced, exactly."""

import math

import numpy as np
import pytest
from scipy import ndimage

from controllers.crop_obstacles import label8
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
