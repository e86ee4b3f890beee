"""carnav_env.pathfinding: laws of the navigation function, the search and the raster."""

import math

import numpy as np
import pytest
from scipy import ndimage
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from carnav_env import layout_routes as lr
from carnav_env import pathfinding as pf
from carnav_env.scenarios import Layout, box_polygon, make_scenario

MOVES = [(1, 0, 1.0), (-1, 0, 1.0), (0, 1, 1.0), (0, -1, 1.0)] + [
    (dr, dc, math.sqrt(2.0)) for dr in (1, -1) for dc in (1, -1)
]


def scipy_distances(cost, cell, source):
    """Cost-to-go by scipy's Dijkstra on the same graph, built independently."""
    ny, nx = cost.shape
    ok = np.isfinite(cost)
    rows, cols, weights = [], [], []
    for r in range(ny):
        for c in range(nx):
            if not ok[r, c]:
                continue
            for dr, dc, length in MOVES:
                rr, cc = r + dr, c + dc
                if not (0 <= rr < ny and 0 <= cc < nx and ok[rr, cc]):
                    continue
                if dr and dc and not (ok[rr, c] and ok[r, cc]):
                    continue
                rows.append(rr * nx + cc)  # edge b -> a: distances *to* the source
                cols.append(r * nx + c)
                weights.append(0.5 * (cost[r, c] + cost[rr, cc]) * length * cell)
    graph = csr_matrix((weights, (rows, cols)), shape=(ny * nx, ny * nx))
    return dijkstra(graph, directed=True, indices=source[0] * nx + source[1]).reshape(ny, nx)


def random_costs(rng, shape=(24, 31), density=0.3):
    occ = rng.random(shape) < density
    occ = occ | np.roll(occ, 1, axis=0) & (rng.random(shape) < 0.5)
    cost = pf.step_costs(pf.obstacle_distance(occ, 0.5), 0.0, 1.5, 2.0)
    cost[occ] = np.inf
    return cost


@pytest.mark.parametrize("seed", range(6))
def test_navigation_function_equals_scipy_dijkstra(seed):
    rng = np.random.default_rng(seed)
    cost = random_costs(rng)
    free = np.argwhere(np.isfinite(cost))
    src = tuple(free[rng.integers(len(free))])
    nav = pf.navigation_function(cost, [[src[0], src[1], 0.0]], 0.5)
    ref = scipy_distances(cost, 0.5, src)
    assert np.array_equal(np.isfinite(nav.distance), np.isfinite(ref))
    fin = np.isfinite(ref)
    np.testing.assert_allclose(nav.distance[fin], ref[fin], rtol=1e-12, atol=1e-12)


def neighbours(cost, r, c):
    ny, nx = cost.shape
    ok = np.isfinite(cost)
    for dr, dc, _ in MOVES:
        rr, cc = r + dr, c + dc
        if 0 <= rr < ny and 0 <= cc < nx and ok[rr, cc]:
            if dr and dc and not (ok[rr, c] and ok[r, cc]):
                continue
            yield rr, cc


@pytest.mark.parametrize("name, seed", [("random", 1), ("random", 5), ("trap", 2), ("trap", 7)])
def test_no_local_minimum_on_the_ground_truth(name, seed):
    """Every reachable free cell but the goal has a strictly lower neighbour it can move to."""
    layout = make_scenario(name, difficulty=1.0).sample(np.random.default_rng(seed))
    lat = pf.Lattice.covering(layout.bounds, 0.5, margin=1.0)
    clear = lr.clearance_field(layout, lat)
    cost = pf.step_costs(clear, 0.6, 2.0, 3.0)
    goal = lat.cell_of(*layout.target)
    nav = pf.navigation_function(cost, [[*goal, 0.0]], lat.cell)
    d = nav.distance
    reachable = np.argwhere(np.isfinite(d))
    assert len(reachable) > 0.3 * np.isfinite(cost).sum()
    for r, c in reachable:
        if (r, c) == goal:
            continue
        assert min(d[rr, cc] for rr, cc in neighbours(cost, r, c)) < d[r, c]
    # Descending the parents from the start always ends at the goal.
    start = lat.cell_of(*layout.start[:2])
    path = pf.extract_path(nav, start)
    assert tuple(path[0]) == start and tuple(path[-1]) == goal
    assert np.all(np.diff(d[path[:, 0], path[:, 1]]) < 0)


MAZE = """
#########
#S..#...#
###.#.#.#
#...#.#.#
#.###.#.#
#.....#G#
#########
"""


def parse(maze):
    rows = [list(line) for line in maze.strip().splitlines()][::-1]  # row 0 = bottom
    grid = np.array(rows)
    cost = np.where(grid == "#", np.inf, 1.0)
    start = tuple(np.argwhere(grid == "S")[0])
    goal = tuple(np.argwhere(grid == "G")[0])
    return cost, start, goal


def test_small_maze_known_answer_and_blocked_variant():
    cost, start, goal = parse(MAZE)
    nav = pf.navigation_function(cost, [[*goal, 0.0]], 1.0)
    # By hand: S right 2, down 2, left 2, down 2, right 4, up 4, right 2, down 4 = 22
    # orthogonal moves; every corner has a wall cell beside it, so no diagonal cuts one.
    assert nav.distance[start] == pytest.approx(22.0)
    path = pf.extract_path(nav, start)
    assert len(path) == 23
    lat = pf.Lattice(0.0, 0.0, 1.0, cost.shape[1], cost.shape[0])
    found = pf.astar(cost, lat, [[*start, 0.0]], [[*goal, 0.0]], tuple(lat.centres([goal])[0]))
    assert found.cost == pytest.approx(22.0) and len(found.cells) == 23
    blocked = cost.copy()
    blocked[2, 7] = np.inf  # close the last corridor
    nav = pf.navigation_function(blocked, [[*goal, 0.0]], 1.0)
    assert math.isinf(nav.distance[start]) and len(pf.extract_path(nav, start)) == 0
    found = pf.astar(blocked, lat, [[*start, 0.0]], [[*goal, 0.0]], (7.5, 1.5))
    assert math.isinf(found.cost) and len(found.cells) == 0


@pytest.mark.parametrize("seed", range(8))
def test_astar_is_optimal_like_dijkstra_for_inner_and_border_goals(seed):
    rng = np.random.default_rng(100 + seed)
    cost = random_costs(rng, (40, 40), 0.25)
    lat = pf.Lattice(0.0, 0.0, 0.5, 40, 40)
    free = np.argwhere(np.isfinite(cost))
    start = tuple(free[rng.integers(len(free))])
    # A goal inside: the terminal is its cell with the remaining straight line.
    goal_cell = tuple(free[rng.integers(len(free))])
    goal = tuple(lat.centres([goal_cell])[0] + rng.uniform(-0.2, 0.2, 2))
    tau = math.dist(lat.centres([goal_cell])[0], goal)
    nav = pf.navigation_function(cost, [[*goal_cell, tau]], 0.5)
    found = pf.astar(cost, lat, [[*start, 0.0]], [[*goal_cell, tau]], goal)
    assert found.cost == pytest.approx(nav.distance[start], rel=1e-12)
    # A goal beyond the border: the border cells, each with its straight line to it.
    far = (rng.uniform(-30, 50), 45.0)
    terms = pf.border_sources(lat, far, np.isfinite(cost))
    nav = pf.navigation_function(cost, terms, 0.5)
    found = pf.astar(cost, lat, [[*start, 0.0]], terms, far)
    assert found.cost == pytest.approx(nav.distance[start], rel=1e-12)
    if math.isfinite(found.cost):
        assert tuple(found.cells[0]) == start
        end = tuple(found.cells[-1])
        assert end[0] in (0, 39) or end[1] in (0, 39)


@pytest.mark.parametrize("seed", range(5))
def test_shortcut_links_see_no_blocked_cell_and_never_lengthen(seed):
    rng = np.random.default_rng(seed)
    cost = random_costs(rng, (40, 40), 0.2)
    blocked = ~np.isfinite(cost)
    labels, _ = ndimage.label(~blocked)
    biggest = np.argmax(np.bincount(labels.ravel())[1:]) + 1
    goal = np.argwhere(labels == biggest)[0]
    nav = pf.navigation_function(cost, [[*goal, 0.0]], 1.0)
    far = np.where(np.isfinite(nav.distance), nav.distance, -1.0)
    start = np.unravel_index(int(np.argmax(far)), far.shape)  # the farthest reachable cell
    cells = pf.extract_path(nav, start)
    assert len(cells) > 10
    taut = pf.shortcut(blocked, cells)
    assert tuple(taut[0]) == tuple(cells[0]) and tuple(taut[-1]) == tuple(cells[-1])
    for a, b in zip(taut[:-1], taut[1:], strict=True):
        assert pf.line_of_sight(blocked, tuple(a), tuple(b))
        assert pf.line_of_sight(blocked, tuple(b), tuple(a))
    assert pf.path_length(taut) <= pf.path_length(cells) + 1e-9


def test_line_of_sight_known_answers():
    blocked = np.zeros((5, 5), dtype=bool)
    blocked[2, 2] = True
    assert not pf.line_of_sight(blocked, (0, 0), (4, 4))  # through the blocked centre
    assert pf.line_of_sight(blocked, (0, 0), (0, 4))
    assert pf.line_of_sight(blocked, (0, 1), (4, 1))
    blocked = np.zeros((3, 3), dtype=bool)
    blocked[0, 1] = True  # a diagonal step past a blocked corner cell is not allowed
    assert not pf.line_of_sight(blocked, (0, 0), (1, 1))
    assert pf.line_of_sight(blocked, (1, 0), (2, 1))


def numpy_clearance(layout, lat):
    """Independent reference: vectorised point-to-shape distances."""
    x = lat.x_min + (np.arange(lat.nx) + 0.5) * lat.cell
    y = lat.y_min + (np.arange(lat.ny) + 0.5) * lat.cell
    px, py = np.meshgrid(x, y)
    best = np.full(px.shape, np.inf)
    for cx, cy, r in layout.circles:
        best = np.minimum(best, np.hypot(px - cx, py - cy) - r)

    def seg_dist(a, b):
        ab = b - a
        t = np.clip(((px - a[0]) * ab[0] + (py - a[1]) * ab[1]) / (ab @ ab), 0, 1)
        return np.hypot(px - a[0] - t * ab[0], py - a[1] - t * ab[1])

    for poly in layout.polygons:
        edges = [seg_dist(poly[i], poly[(i + 1) % len(poly)]) for i in range(len(poly))]
        d = np.min(edges, axis=0)
        inside = np.ones(px.shape, dtype=bool)
        for i in range(len(poly)):
            a, b = poly[i], poly[(i + 1) % len(poly)]
            inside &= (b[0] - a[0]) * (py - a[1]) - (b[1] - a[1]) * (px - a[0]) >= 0
        best = np.minimum(best, np.where(inside, -d, d))
    if layout.walls:
        for s in layout.wall_segments():
            best = np.minimum(best, seg_dist(s[:2], s[2:]))
    return best


@pytest.mark.parametrize("name", ["random", "trap"])
def test_clearance_field_matches_an_independent_computation(name):
    for seed in range(3):
        layout = make_scenario(name, difficulty=1.0).sample(np.random.default_rng(seed))
        lat = pf.Lattice.covering(layout.bounds, 0.4, margin=1.0)
        got = lr.clearance_field(layout, lat)
        np.testing.assert_allclose(got, numpy_clearance(layout, lat), atol=1e-9)
        assert (got < 0).any()  # some cell centres lie inside an obstacle


def test_first_contact_known_distances():
    occ = np.zeros((20, 20), dtype=bool)
    occ[10, 10] = True  # centre (5.25, 5.25) at cell 0.5
    lat = pf.Lattice(0.0, 0.0, 0.5, 20, 20)
    line = np.array([[0.0, 6.0], [10.0, 6.0]])  # passes 0.75 m from that centre
    assert pf.first_contact(occ, lat, line, 0.7) == -1.0
    s = pf.first_contact(occ, lat, line, 0.8)
    # The first sample within 0.8 m: x = 5.25 − sqrt(0.8² − 0.75²), on the quarter-cell grid.
    exact = 5.25 - math.sqrt(0.8**2 - 0.75**2)
    assert exact <= s < exact + 0.125
    assert pf.first_contact(occ, lat, line, 0.8, skip=6.0) == -1.0


def test_shortest_path_on_a_wall_with_a_gap():
    # A wall across the arena at x = 10 with a gap at y in [4, 6]; start (0, 0), goal (20, 0).
    wall = (box_polygon(10.0, -5.0, 0.4, 18.0), box_polygon(10.0, 8.0, 0.4, 4.0))
    layout = Layout(np.zeros((0, 3)), wall, (0.0, 0.0, 0.0), (20.0, 0.0), (-2, -14, 22, 10), True)
    route = lr.shortest_path(layout, 0.5, cell=0.1)
    # Taut: round the gap's lower corners (inflated by 0.5 m), then straight to the goal.
    corner = (10.0, 4.0 + 0.5)  # through this point the path is a little too short
    lower = math.dist((0, 0), corner) + math.dist(corner, (20, 0))
    assert lower - 0.1 <= route.length <= lower + 0.5
    crossing = route.points[np.argmin(np.abs(route.points[:, 0] - 10.0))]
    assert 4.0 < crossing[1] < 6.0
    closed = Layout(np.zeros((0, 3)), (box_polygon(10, -2, 0.4, 24),), (0, 0, 0), (20, 0),
                    (-2, -14, 22, 10), True)  # fmt: skip
    assert math.isinf(lr.shortest_path(closed, 0.5).length)


def test_step_costs_and_bad_radii():
    d = np.array([0.0, 0.5, 1.0, 1.5, 3.0])
    cost = pf.step_costs(d, 0.5, 1.5, 2.0)
    assert np.isinf(cost[:2]).all()
    assert cost[2] == pytest.approx(1.0 + 2.0 * 0.25)
    assert cost[3] == cost[4] == 1.0
    with pytest.raises(ValueError, match="soft_radius"):
        pf.step_costs(d, 1.0, 0.5, 1.0)
