"""MissionProgress: arrivals one at a time inside the radius, distances left/along, the fence."""

from __future__ import annotations

import math

import pytest

from carnav_env.missions import Mission
from carnav_env.missions.progress import MissionProgress

ORIGIN = (14.036, 100.728, 2.0)


def test_arrivals_distances_and_fence():
    m = Mission.from_xy(
        ORIGIN,
        [(10.0, 0.0), (10.0, 20.0)],
        start_xy=(0.0, 0.0),
        fence_xy=[(-5, -5), (15, -5), (15, 25), (-5, 25)],
        acceptance_radius=1.5,
    )
    p = MissionProgress(m, fence_margin=2.0)
    assert (p.index, p.n, p.target) == (0, 2, pytest.approx((10.0, 0.0), abs=1e-6))
    assert p.distance_left(0.0, 0.0) == pytest.approx(30.0, abs=1e-6)
    assert p.distance_along(0.0, 0.0) == pytest.approx(0.0, abs=1e-6)
    assert not p.update(8.4, 0.0, t=1.0)  # 1.6 m away: outside the radius
    assert p.update(8.6, 0.0, t=2.0) and p.index == 1 and p.arrivals == [2.0]
    assert not p.update(8.6, 0.0)  # the next waypoint is 20 m away
    assert p.distance_left(10.0, 10.0) == pytest.approx(10.0, abs=1e-6)
    assert p.distance_along(10.0, 10.0) == pytest.approx(20.0, abs=1e-6)
    assert p.update(10.0, 19.0) and p.complete and p.target == pytest.approx((10.0, 20.0))
    assert p.distance_left(0.0, 0.0) == 0.0 and not p.update(10.0, 20.0)
    assert p.clearance(0.0, 0.0) == pytest.approx(5.0, abs=1e-6)
    assert not p.breached(12.9, 10.0) and p.breached(13.1, 10.0)  # 2.1 / 1.9 m inside
    p.reset()
    assert p.index == 0 and p.arrivals == []


def test_start_on_waypoint_zero_and_no_fence():
    m = Mission.from_xy(ORIGIN, [(0.0, 0.0), (6.0, 8.0)])
    p = MissionProgress(m)
    assert p.leg_lengths == pytest.approx([0.0, 10.0])
    assert p.update(0.0, 0.0) and p.index == 1
    assert p.clearance(1e6, 1e6) == math.inf and not p.breached(1e6, 1e6)


def test_bad_arguments_are_named():
    with pytest.raises(ValueError, match="MissionProgress.mission must be a Mission"):
        MissionProgress("route.gpx")
    m = Mission.from_xy(ORIGIN, [(0.0, 0.0), (6.0, 8.0)])
    with pytest.raises(ValueError, match=r"MissionProgress.fence_margin=nan is invalid"):
        MissionProgress(m, fence_margin=float("nan"))
