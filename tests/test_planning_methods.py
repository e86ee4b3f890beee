"""The Dijkstra navigation function against scikit-fmm, and the planning-methods bench.

Tolerances follow from the two metrics. Dijkstra on the 8-connected lattice with unit
cost measures the octile length of a lattice path, which lies between the Euclidean
length and √(4 − 2√2) ≈ 1.0824 times it (equal along the axes and diagonals), and
is never shorter than the geodesic in the free cells. Fast marching solves the Eikonal
equation |∇T| = 1, i.e. the Euclidean geodesic, to a discretisation error of a
fraction of a cell (measured: ≤ 0.33 cell over 40 cells, order 2). So on a free grid
T = Euclidean ± ½ cell, and around obstacles −½ cell ≤ D − T ≤ 0.0824·T + ½ cell.
"""

import math

import numpy as np
import pytest

from benchmarks.speed import planning_methods as pm
from benchmarks.speed.planning_queries import PlanningQuery, sensor_queries
from carnav_env import pathfinding as pf

H = 0.5  # cell [m]
OCTILE_MAX = math.sqrt(4.0 - 2.0 * math.sqrt(2.0))  # largest octile / Euclidean ratio


def _fields(blocked: np.ndarray, goal_cell: tuple[int, int]):
    """Dijkstra's cost-to-go, skfmm's distance and the Euclidean distance to a cell centre."""
    g = ((goal_cell[1] + 0.5) * H, (goal_cell[0] + 0.5) * H)
    q = PlanningQuery("test", "test", blocked, H, (g[0], g[1], 0.0), g)
    cost = np.where(blocked, np.inf, 1.0)
    dijkstra = pf.navigation_function(cost, [[*goal_cell, 0.0]], H).distance
    fmm = pm.fmm_field(q)
    rows, cols = np.indices(blocked.shape)
    euclid = H * np.hypot(rows - goal_cell[0], cols - goal_cell[1])
    return dijkstra, fmm, euclid


def test_on_a_free_grid_dijkstra_is_octile_and_fmm_euclidean():
    pytest.importorskip("skfmm")
    n, g = 81, (40, 40)
    dijkstra, fmm, euclid = _fields(np.zeros((n, n), dtype=bool), g)
    rows, cols = np.indices((n, n))
    a, b = np.abs(rows - g[0]), np.abs(cols - g[1])
    octile = H * (np.maximum(a, b) + (math.sqrt(2.0) - 1.0) * np.minimum(a, b))
    np.testing.assert_allclose(dijkstra, octile, rtol=0, atol=1e-9)
    assert np.all(np.abs(fmm - euclid) <= 0.5 * H)
    far = euclid > 4 * H
    assert (dijkstra[far] / fmm[far]).max() > 1.07  # the 22.5° directions show the excess
    assert np.all(dijkstra[far] <= OCTILE_MAX * (fmm[far] + 0.5 * H))  # and no more
    axis = (a == 0) | (b == 0)
    assert np.all(np.abs(dijkstra - fmm)[axis & far] <= 0.5 * H)  # along the axes: equal


def test_around_walls_dijkstra_is_bounded_by_fmm_and_both_reach_the_same_cells():
    pytest.importorskip("skfmm")
    n, g = 81, (40, 30)
    blocked = np.zeros((n, n), dtype=bool)
    blocked[10:60, 50:53] = True  # a wall beside the goal: the far side is reached round it
    blocked[70:, 20:22] = True  # a wall from the border
    blocked[5:15, 5] = blocked[5:15, 15] = blocked[5, 5:16] = blocked[14, 5:16] = True  # a box
    dijkstra, fmm, _ = _fields(blocked, g)
    np.testing.assert_array_equal(np.isfinite(dijkstra), np.isfinite(fmm))
    assert np.isinf(dijkstra[10, 10])  # inside the closed box
    both = np.isfinite(fmm) & (fmm > 4 * H)
    diff = dijkstra[both] - fmm[both]
    assert diff.min() >= -0.5 * H
    assert np.all(diff <= (OCTILE_MAX - 1.0) * fmm[both] + 0.5 * H)
    behind = (slice(20, 50), slice(60, 75))  # cells hidden behind the first wall
    straight = H * np.hypot(*np.meshgrid(np.arange(60, 75) - g[1], np.arange(20, 50) - g[0]))
    assert np.all(fmm[behind] > straight + H)  # the fields go round, not through


def _corridor_query() -> PlanningQuery:
    blocked = np.zeros((40, 60), dtype=bool)
    blocked[:, 0] = blocked[:, -1] = blocked[0, :] = blocked[-1, :] = True
    blocked[0:30, 28:32] = True  # a wall from the bottom: the route goes over it
    return PlanningQuery("wall", "test", blocked, H, (5.0, 3.0, 0.0), (25.0, 3.0))


def test_fmm_route_goes_round_the_wall_about_as_short_as_dijkstra():
    pytest.importorskip("skfmm")
    q = _corridor_query()
    route, _ = pm.plan_dijkstra(q)
    ref = pf.path_length(route.points)
    result, _, _ = pm.plan_fmm(q)
    outcome = pm.measure(q, result, ref, 1.0)
    assert outcome.success  # found, and no sample in an impassable cell
    assert 0.97 < outcome.length_ratio < 1.03
    assert pm.collision_free(q, route.points)
    assert not pm.collision_free(q, np.array([q.start[:2], q.goal]))  # the straight line hits


def test_cusps_and_curvature_of_an_arc_then_a_reverse():
    r = 2.0
    t = np.linspace(0.0, math.pi / 2, 200)
    arc = np.column_stack((r * np.sin(t), r * (1.0 - np.cos(t))))  # forwards, turning left
    back = arc[-1] - np.outer(np.linspace(0.0, 3.0, 60)[1:], [0.0, 1.0])  # reverse along -y
    points = np.vstack((arc, back))
    headings = np.concatenate((t, np.full(len(back), math.pi / 2)))
    cusps, kappa = pm.cusps_and_curvature(points, headings)
    assert cusps == 1
    assert kappa == pytest.approx(1.0 / r, rel=1e-3)


def test_a_method_whose_library_is_missing_gives_one_skip_row(monkeypatch):
    real = pm.importlib.util.find_spec
    monkeypatch.setattr(
        pm.importlib.util, "find_spec", lambda name: None if name == "skfmm" else real(name)
    )
    assert pm.missing_library("fmm") == "scikit-fmm"
    assert pm.missing_library("dijkstra") is None
    summaries, extras = pm.run_methods([_corridor_query()], 1.2, repeats=1)
    by_method = {s.method: s for s in summaries}
    rows = pm.summary_rows(by_method["fmm"])
    assert len(rows) == 1
    assert rows[0][0] == (
        "test fmm: skipped, scikit-fmm is not installed (pip install 'carnav[planning-peers]')"
    )
    assert math.isnan(rows[0][1])
    assert pm.fmm_rows("test", extras) == []
    assert "| test | fmm | skipped: scikit-fmm is not installed |" in pm.markdown_table(
        [("test", summaries, extras)]
    )
    assert [o.success for o in by_method["dijkstra"].outcomes] == [True]


def test_on_ground_truth_layouts_astar_is_as_short_as_the_dijkstra_navigation_function():
    from benchmarks.speed.planning_queries import ground_truth_queries

    queries = ground_truth_queries("trap", (0.5,), range(2), 0.4)
    queries += ground_truth_queries("random", (1.0,), range(2), 0.4)
    assert len(queries) == 4  # every endpoint lies in a passable cell
    for q in queries:
        (sr, sc), (gr, gc) = q.lattice.cell_of(*q.start[:2]), q.lattice.cell_of(*q.goal)
        cost = np.where(q.blocked, np.inf, 1.0)
        value = pf.navigation_function(cost, [[gr, gc, 0.0]], q.cell).distance[sr, sc]
        found = pf.astar(
            cost, q.lattice, [(sr, sc, 0.0)], [(gr, gc, 0.0)], q.lattice.centres([(gr, gc)])[0]
        )
        assert math.isfinite(value)  # the trap family is solvable by construction
        assert found.cost == pytest.approx(value, rel=1e-12)  # A* is optimal
        route, _ = pm.plan_dijkstra(q)
        assert pm.collision_free(q, route.points)
        assert pf.path_length(route.points) <= value + 2 * q.cell  # taut ≤ lattice path


def test_sensor_queries_are_the_policys_map_windows():
    queries, left_out = sensor_queries([("paper", {}, 0)], every=20, max_steps=41)
    assert len(queries) + left_out == 3
    for q in queries:
        assert q.blocked.shape == (128, 128) and q.cell == 0.5
        assert q.endpoints_free()
        assert pm.plan_dijkstra(q)[0].found
