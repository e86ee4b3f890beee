"""The global layer's planning method, chosen by measurement (docs/ALGORITHMS.md §6.7).

The same queries (:mod:`benchmarks.speed.planning_queries`: inflated ground truth of
``random`` and ``trap`` layouts, and sensor-built map windows recorded along
``potential-field-global`` episodes) are solved by each method:

* ``dijkstra``: the project's navigation function (:func:`carnav_env.pathfinding.
  navigation_function`, 8-connected, unit cost per metre) from the goal over the whole
  mask, the parent chain from the start pulled taut (:func:`~carnav_env.pathfinding.
  shortcut`). Its length is the reference ("the Dijkstra optimum").
* ``astar``: the project's A* (:func:`carnav_env.pathfinding.astar`) start → goal,
  pulled taut the same way (the planner's method).
* ``fmm``: scikit-fmm's fast marching (``skfmm.distance``) from a disc of one cell round
  the goal with the impassable cells masked: the Eikonal solution, a navigation function
  closer to the Euclidean geodesic; the route descends its gradient from the start
  (quarter-cell steps, bilinear gradient, Neumann at masked cells).
* ``ompl-rs``: OMPL's ``ReedsSheppStateSpace`` (turning radius
  ``wheelbase / tan(max_steer)``, reversing allowed) with ``SimpleSetup``'s default
  planner, a Python state-validity callable on the mask, first exact solution within the
  time limit, then ``simplifySolution``. The goal heading is the last leg's direction of
  the ``dijkstra`` route (Reeds–Shepp needs one).
* ``ompl-rs-connect``: the same with OMPL's ``RRTConnect`` (bidirectional, the fastest
  to a first solution of the planners tried here: LBKPIECE1, KPIECE1, RRTConnect).
* ``rsplan-route``: ``rsplan`` Reeds–Shepp curves between consecutive vertices of the
  ``dijkstra`` route (headings: the start's, the legs' bisectors, the last leg's); it
  succeeds when no curve enters an impassable cell. Its time includes the route's.

Per query: time (wall, and processor time, which a loaded machine inflates less),
success (a path, none of whose samples lies in an impassable cell, when ``dijkstra``
finds one; "found" counts paths returned at all), length relative to ``dijkstra``'s, and
for the heading paths the number of cusps (reversals) and whether the curvature stays
within the turning radius (measured on the samples, not taken from the library). For
``fmm``: the field solve's time and the field's relative difference from the Dijkstra
navigation function (both from the goal cell's centre). A method whose library is
missing gives one row saying so.
``python -m benchmarks.speed.planning_methods`` prints the markdown table of
docs/ALGORITHMS.md §6.7.
"""

from __future__ import annotations

import importlib.util
import math
import statistics
import time
from collections.abc import Callable, Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from benchmarks.speed.planning_queries import PlanningQuery, ground_truth_queries, sensor_queries
from carnav_env import pathfinding as pf
from carnav_env.config import VehicleParams

METHODS: tuple[str, ...] = (
    "dijkstra",
    "astar",
    "fmm",
    "ompl-rs",
    "ompl-rs-connect",
    "rsplan-route",
)
"""The compared methods, in table order."""

HEADING_METHODS: frozenset[str] = frozenset({"ompl-rs", "ompl-rs-connect", "rsplan-route"})
"""The methods whose paths carry headings (cusps and turning radius are measured)."""

LIBRARIES: dict[str, tuple[str, str]] = {
    "fmm": ("skfmm", "scikit-fmm"),
    "ompl-rs": ("ompl", "ompl"),
    "ompl-rs-connect": ("ompl", "ompl"),
    "rsplan-route": ("rsplan", "rsplan"),
}
"""Method → (import name, package) of the optional library it needs."""

SAMPLE_STEP = 0.05
"""Arc length between the samples of an ``rsplan`` path (collision and curvature checks) [m]."""

OMPL_CHECK_STEP = 0.01
"""Arc length between the samples of an OMPL path for the checks [m] (taken after timing)."""

OMPL_TIME_LIMIT = 1.0
"""Longest OMPL solve per query [s] (a failure beyond it)."""

CURVATURE_TOLERANCE = 0.02
"""A path respects the turning radius R when its sampled curvature is ≤ (1 + this) / R."""


def turning_radius(vehicle: VehicleParams) -> float:
    """Minimum turning radius ``wheelbase / tan(max_steer)`` [m] (of the rear axle)."""
    return vehicle.wheelbase / math.tan(vehicle.max_steer)


def missing_library(method: str) -> str | None:
    """The package that ``method`` needs and that is not installed, or ``None``."""
    if method not in LIBRARIES:
        return None
    module, package = LIBRARIES[method]
    return None if importlib.util.find_spec(module) is not None else package


class PlanResult(NamedTuple):
    """One method's answer to one query."""

    points: NDArray[np.float64]
    """``(n, 2)`` path from the start to the goal [m]; empty when none was found."""
    seconds: float
    """Wall time of the solve [s]."""
    headings: NDArray[np.float64] | None = None
    """``(n,)`` heading of each point [rad] (heading paths only)."""
    cpu_seconds: float = math.nan
    """Processor time of the solve [s] (less inflated than wall time on a loaded machine)."""

    @property
    def found(self) -> bool:
        """Whether a path was returned."""
        return len(self.points) > 1


class _Clock:
    """Wall and processor time since it was made."""

    def __init__(self) -> None:
        self.wall, self.cpu = time.perf_counter(), time.process_time()

    def result(
        self, points: NDArray[np.float64], headings: NDArray[np.float64] | None = None
    ) -> PlanResult:
        """A :class:`PlanResult` timed from the clock's start to now."""
        wall, cpu = time.perf_counter() - self.wall, time.process_time() - self.cpu
        return PlanResult(points, wall, headings, cpu)

    def fail(self) -> PlanResult:
        """An empty :class:`PlanResult` timed to now."""
        return self.result(np.zeros((0, 2)))


def _cells(q: PlanningQuery) -> tuple[tuple[int, int], tuple[int, int]]:
    lat = q.lattice
    return lat.cell_of(*q.start[:2]), lat.cell_of(*q.goal)


# ------------------------------------------------------------------------- grid methods
def route_points(q: PlanningQuery, taut: NDArray[np.int64]) -> NDArray[np.float64]:
    """A taut cell chain as a polyline from the start to the goal [m].

    The start and the goal lie in the chain's end cells; a link from them to the next
    cell centre may clip a blocked cell's corner, so an end cell's centre is dropped
    only where the direct link stays free (:func:`collision_free`).
    """
    pts = np.vstack([q.start[:2], q.lattice.centres(taut), q.goal])
    if len(pts) > 2 and collision_free(q, pts[[0, 2]]):
        pts = np.delete(pts, 1, axis=0)
    if len(pts) > 2 and collision_free(q, pts[[-3, -1]]):
        pts = np.delete(pts, -2, axis=0)
    return pts


def plan_dijkstra(q: PlanningQuery) -> tuple[PlanResult, NDArray[np.float64]]:
    """The ``dijkstra`` route and the navigation function (cost-to-go [m]) it came from."""
    clock = _Clock()
    (sr, sc), (gr, gc) = _cells(q)
    cost = np.where(q.blocked, np.inf, 1.0)
    nav = pf.navigation_function(cost, [[gr, gc, 0.0]], q.cell)
    cells = pf.extract_path(nav, (sr, sc))
    if len(cells) == 0:
        return clock.fail(), nav.distance
    return clock.result(route_points(q, pf.shortcut(q.blocked, cells))), nav.distance


def plan_astar(q: PlanningQuery) -> PlanResult:
    """The ``astar`` route (the planner's search) start → goal, pulled taut."""
    clock = _Clock()
    lat = q.lattice
    (sr, sc), (gr, gc) = _cells(q)
    cost = np.where(q.blocked, np.inf, 1.0)
    centre = lat.centres([(gr, gc)])[0]
    found = pf.astar(cost, lat, [(sr, sc, 0.0)], [(gr, gc, math.dist(centre, q.goal))], q.goal)
    if len(found.cells) == 0:
        return clock.fail()
    return clock.result(route_points(q, pf.shortcut(q.blocked, found.cells)))


def fmm_field(q: PlanningQuery) -> NDArray[np.float64]:
    """scikit-fmm's distance [m] to the goal over the passable cells (``inf``: unreachable).

    The zero level set is a circle of one cell round the goal (``phi`` = distance to
    the goal − one cell), so the field is that distance plus one cell.
    """
    import skfmm

    ny, nx = q.blocked.shape
    ys = (np.arange(ny) + 0.5) * q.cell - q.goal[1]
    xs = (np.arange(nx) + 0.5) * q.cell - q.goal[0]
    phi = np.hypot(xs[None, :], ys[:, None]) - q.cell
    t = skfmm.distance(np.ma.MaskedArray(phi, q.blocked), dx=q.cell)
    return np.where(np.ma.getmaskarray(t), np.inf, np.ma.getdata(t) + q.cell)


def _neumann_gradient(field: NDArray[np.float64], cell: float) -> tuple[NDArray, NDArray]:
    """Central differences, a missing (infinite) neighbour replaced by the cell itself."""
    f = np.where(np.isfinite(field), field, np.nan)
    p = np.pad(f, 1, constant_values=np.nan)

    def side(a: NDArray) -> NDArray:
        return np.where(np.isnan(a), f, a)

    gx = (side(p[1:-1, 2:]) - side(p[1:-1, :-2])) / (2.0 * cell)
    gy = (side(p[2:, 1:-1]) - side(p[:-2, 1:-1])) / (2.0 * cell)
    return np.nan_to_num(gx), np.nan_to_num(gy)


def descend(
    field: NDArray[np.float64], q: PlanningQuery, step: float | None = None
) -> NDArray[np.float64]:
    """Points from the start down ``field``'s bilinear gradient to within a cell of the goal.

    Steps of a quarter cell (``step``); a step that would enter an impassable cell slides
    along the wall (one component of the step); the last link to the goal is taken once
    it is within a cell and that link stays free. Empty when the descent stalls (zero
    gradient, or no step stays free) or takes more than 8 × (nx + ny) cell lengths.
    """
    gx, gy = _neumann_gradient(field, q.cell)
    ny, nx = field.shape
    h = 0.25 * q.cell if step is None else step
    flat = q.blocked.ravel().tolist()
    gxl, gyl = gx.tolist(), gy.tolist()
    x, y = q.start[0], q.start[1]
    gxp, gyp = q.goal
    pts = [(x, y)]
    for _ in range(int(8 * (nx + ny) * q.cell / h)):
        if math.hypot(x - gxp, y - gyp) <= q.cell and collision_free(
            q, np.array([(x, y), (gxp, gyp)])
        ):
            pts.append((gxp, gyp))
            return np.array(pts)
        u, v = x / q.cell - 0.5, y / q.cell - 0.5
        j0, i0 = min(max(int(math.floor(u)), 0), nx - 2), min(max(int(math.floor(v)), 0), ny - 2)
        a, b = min(max(u - j0, 0.0), 1.0), min(max(v - i0, 0.0), 1.0)
        w00, w01, w10, w11 = (1 - a) * (1 - b), a * (1 - b), (1 - a) * b, a * b
        lo, hi = gxl[i0], gxl[i0 + 1]
        dx = w00 * lo[j0] + w01 * lo[j0 + 1] + w10 * hi[j0] + w11 * hi[j0 + 1]
        lo, hi = gyl[i0], gyl[i0 + 1]
        dy = w00 * lo[j0] + w01 * lo[j0 + 1] + w10 * hi[j0] + w11 * hi[j0 + 1]
        n = math.hypot(dx, dy)
        if n < 1e-9:
            break
        ux, uy = dx / n, dy / n
        # Geodesics wrap round convex corners, where the discrete gradient cuts in: then
        # slide along the wall (the step's larger component first, then the other).
        for sx, sy in (
            ((ux, uy), (ux, 0.0), (0.0, uy))
            if abs(ux) >= abs(uy)
            else ((ux, uy), (0.0, uy), (ux, 0.0))
        ):
            nx_, ny_ = x - h * sx, y - h * sy
            c, r = int(math.floor(nx_ / q.cell)), int(math.floor(ny_ / q.cell))
            if (sx or sy) and 0 <= r < ny and 0 <= c < nx and not flat[r * nx + c]:
                c_was, r_was = int(math.floor(x / q.cell)), int(math.floor(y / q.cell))
                if r == r_was or c == c_was or not (flat[r_was * nx + c] or flat[r * nx + c_was]):
                    break  # (a diagonal step must not cut a blocked corner)
        else:
            break
        x, y = nx_, ny_
        pts.append((x, y))
    return np.zeros((0, 2))


def plan_fmm(q: PlanningQuery) -> tuple[PlanResult, float, NDArray[np.float64]]:
    """The ``fmm`` route, the field solve's time [s] and the field [m]."""
    clock = _Clock()
    field = fmm_field(q)
    solve = time.perf_counter() - clock.wall
    return clock.result(descend(field, q)), solve, field


# ---------------------------------------------------------------------- heading paths
_OMPL_SEEDED = False


def plan_ompl(
    q: PlanningQuery,
    radius: float,
    goal_heading: float,
    time_limit: float = OMPL_TIME_LIMIT,
    planner: str | None = None,
) -> PlanResult:
    """The ``ompl-rs`` path (see the module docstring), sampled every :data:`OMPL_CHECK_STEP`.

    Its validity checker looks at states a quarter cell apart along each motion.
    ``planner``: a class name of ``ompl.geometric`` (e.g. ``"RRTConnect"``); ``None``:
    ``SimpleSetup``'s default.
    """
    global _OMPL_SEEDED
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    if not _OMPL_SEEDED:  # before any planner: OMPL's random sequence is then repeatable
        ou.setLogLevel(ou.LogLevel.LOG_ERROR)
        ou.RNG.setSeed(1)
        _OMPL_SEEDED = True
    clock = _Clock()
    ny, nx = q.blocked.shape
    space = ob.ReedsSheppStateSpace(radius)
    bounds = ob.RealVectorBounds(2)
    bounds.setLow(0, 0.0)
    bounds.setHigh(0, nx * q.cell)
    bounds.setLow(1, 0.0)
    bounds.setHigh(1, ny * q.cell)
    space.setBounds(bounds)
    ss = og.SimpleSetup(space)
    flat = q.blocked.ravel().tolist()
    inv = 1.0 / q.cell

    def valid(state) -> bool:  # noqa: ANN001  (an OMPL state)
        c, r = math.floor(state.getX() * inv), math.floor(state.getY() * inv)
        return 0 <= r < ny and 0 <= c < nx and not flat[r * nx + c]

    ss.setStateValidityChecker(valid)
    ss.getSpaceInformation().setStateValidityCheckingResolution(
        0.25 * q.cell / space.getMaximumExtent()
    )
    start, goal = space.allocState(), space.allocState()
    start.setX(q.start[0])
    start.setY(q.start[1])
    start.setYaw(q.start[2])
    goal.setX(q.goal[0])
    goal.setY(q.goal[1])
    goal.setYaw(goal_heading)
    ss.setStartAndGoalStates(start, goal, 0.25)
    if planner is not None:
        ss.setPlanner(getattr(og, planner)(ss.getSpaceInformation()))
    ss.solve(time_limit)
    if not ss.haveExactSolutionPath():
        return clock.fail()
    ss.simplifySolution()
    path = ss.getSolutionPath()
    timed = clock.result(np.zeros((0, 2)))
    # Sampled finely (after the clock): a short reversal inside a coarser sample step
    # would read as a sharp turn and hide a cusp.
    path.interpolate(max(2, math.ceil(path.length() / OMPL_CHECK_STEP) + 1))
    xyt = np.array([(s.getX(), s.getY(), s.getYaw()) for s in path.getStates()])
    return timed._replace(points=xyt[:, :2], headings=xyt[:, 2])


def route_headings(points: NDArray[np.float64], start_heading: float) -> NDArray[np.float64]:
    """Headings at a route's vertices: the start's, the legs' bisectors, the last leg's."""
    d = np.diff(points, axis=0)
    legs = np.arctan2(d[:, 1], d[:, 0])
    mid = np.arctan2(np.sin(legs[:-1]) + np.sin(legs[1:]), np.cos(legs[:-1]) + np.cos(legs[1:]))
    return np.concatenate([[start_heading], mid, legs[-1:]])


def plan_rsplan_route(q: PlanningQuery, route: PlanResult, radius: float) -> PlanResult:
    """The ``rsplan-route`` path along ``route`` (the ``dijkstra`` route)."""
    import rsplan

    clock = _Clock()
    h = route_headings(route.points, q.start[2])
    xyt: list[tuple[float, float, float]] = []
    for i in range(len(route.points) - 1):
        a = (float(route.points[i, 0]), float(route.points[i, 1]), float(h[i]))
        b = (float(route.points[i + 1, 0]), float(route.points[i + 1, 1]), float(h[i + 1]))
        wps = rsplan.path(a, b, radius, 0.0, SAMPLE_STEP).waypoints()
        xyt.extend((w.x, w.y, w.yaw) for w in wps[1 if xyt else 0 :])
    arr = np.array(xyt)
    res = clock.result(arr[:, :2], arr[:, 2])
    return res._replace(
        seconds=res.seconds + route.seconds, cpu_seconds=res.cpu_seconds + route.cpu_seconds
    )


# -------------------------------------------------------------------------- measures
def collision_free(q: PlanningQuery, points: NDArray[np.float64]) -> bool:
    """Whether every point of a polyline sampled every quarter cell lies in a passable cell."""
    p = np.asarray(points, dtype=np.float64)
    seg = np.diff(p, axis=0)
    n = np.maximum(np.ceil(np.hypot(seg[:, 0], seg[:, 1]) / (0.25 * q.cell)), 1).astype(int)
    samples = [p[:1]]
    samples += [p[i] + seg[i] * (np.arange(1, k + 1)[:, None] / k) for i, k in enumerate(n)]
    s = np.vstack(samples)
    c = np.floor(s[:, 0] / q.cell).astype(int)
    r = np.floor(s[:, 1] / q.cell).astype(int)
    ny, nx = q.blocked.shape
    inside = (r >= 0) & (r < ny) & (c >= 0) & (c < nx)
    return bool(inside.all() and not q.blocked[r, c].any())


def cusps_and_curvature(
    points: NDArray[np.float64], headings: NDArray[np.float64]
) -> tuple[int, float]:
    """Reversals and largest curvature [1/m] of a sampled heading path.

    A step drives forwards when its displacement points along the heading at its start;
    a cusp is a change of that sign. Curvature is |Δheading| / |Δposition| per step,
    over the steps whose neighbours drive the same way (a step across a cusp is a
    short chord of a longer arc).
    """
    d = np.diff(points, axis=0)
    ds = np.hypot(d[:, 0], d[:, 1])
    along = d[:, 0] * np.cos(headings[:-1]) + d[:, 1] * np.sin(headings[:-1])
    sign = np.where(ds > 1e-6, np.sign(along), 0.0)
    moving = sign != 0
    steps = sign[moving]
    cusps = int(np.count_nonzero(steps[1:] != steps[:-1]))
    # A sample step across a cusp is shorter than the arc it stands for: leave out the
    # steps next to a change of direction.
    same = np.ones(len(sign), dtype=bool)
    same[1:] &= sign[1:] == sign[:-1]
    same[:-1] &= sign[:-1] == sign[1:]
    use = moving & same
    turn = np.abs(np.angle(np.exp(1j * np.diff(headings))))
    kappa = float(np.max(turn[use] / ds[use])) if use.any() else 0.0
    return cusps, kappa


class Outcome(NamedTuple):
    """One method on one query, measured."""

    seconds: float
    cpu_seconds: float
    found: bool
    """A path was returned."""
    success: bool
    """A path was returned and none of its samples lies in an impassable cell."""
    length_ratio: float
    """Path length / the ``dijkstra`` route's (NaN without a path)."""
    cusps: int
    """Reversals (−1 for paths without headings)."""
    radius_ok: bool
    """Curvature within the turning radius (true for paths without headings)."""


def measure(q: PlanningQuery, result: PlanResult, reference: float, radius: float) -> Outcome:
    """Score ``result`` against the ``dijkstra`` route's length ``reference``."""
    if not result.found:
        return Outcome(result.seconds, result.cpu_seconds, False, False, math.nan, -1, True)
    ok = collision_free(q, result.points)
    ratio = pf.path_length(result.points) / reference if reference > 0 else 1.0
    cusps, radius_ok = -1, True
    if result.headings is not None:
        cusps, kappa = cusps_and_curvature(result.points, result.headings)
        radius_ok = kappa <= (1.0 + CURVATURE_TOLERANCE) / radius
    return Outcome(result.seconds, result.cpu_seconds, True, ok, ratio, cusps, radius_ok)


def field_difference(dijkstra: NDArray, fmm: NDArray, cell: float) -> NDArray[np.float64]:
    """``(D − T) / T`` on the cells both fields reach, more than 10 cells from the source.

    Both fields must start from the same point (the goal cell's centre). Nearer, FMM's
    own error at the point source (up to ⅓ cell) dominates the ratio.
    """
    both = np.isfinite(dijkstra) & np.isfinite(fmm) & (fmm > 10 * cell)
    return (dijkstra[both] - fmm[both]) / fmm[both]


class MethodSummary(NamedTuple):
    """One method on one query source."""

    source: str
    method: str
    queries: int
    outcomes: list[Outcome]
    skipped: str | None = None
    """Why the method did not run (its library is missing), else ``None``."""


def _median_times(result: PlanResult, runs: Sequence[PlanResult]) -> PlanResult:
    """``result`` with the median wall and processor times of ``runs``."""
    return result._replace(
        seconds=statistics.median(r.seconds for r in runs),
        cpu_seconds=statistics.median(r.cpu_seconds for r in runs),
    )


def run_methods(
    queries: Sequence[PlanningQuery], radius: float, repeats: int = 3
) -> tuple[list[MethodSummary], dict[str, list[float]]]:
    """Every method on every query that ``dijkstra`` solves.

    Grid methods are timed ``repeats`` times per query (the median counts); the
    sampling planners once. Returns the summaries and the FMM extras: ``field_ms``
    (solve times), ``difference`` (every query's :func:`field_difference` values).
    """
    source = queries[0].source if queries else "?"
    out: dict[str, list[Outcome]] = {m: [] for m in METHODS}
    extras: dict[str, list[float]] = {"field_ms": [], "difference": []}
    skipped = {m: missing_library(m) for m in METHODS}
    solvable = 0
    for q in queries:
        route, nav = plan_dijkstra(q)
        if not route.found:
            continue
        solvable += 1
        ref = pf.path_length(route.points)
        d = [plan_dijkstra(q)[0] for _ in range(repeats)]
        out["dijkstra"].append(measure(q, _median_times(route, d), ref, radius))
        a = [plan_astar(q) for _ in range(repeats)]
        out["astar"].append(measure(q, _median_times(a[0], a), ref, radius))
        if skipped["fmm"] is None:
            f = [plan_fmm(q) for _ in range(repeats)]
            res = _median_times(f[0][0], [r[0] for r in f])
            out["fmm"].append(measure(q, res, ref, radius))
            extras["field_ms"].append(1e3 * statistics.median(r[1] for r in f))
            # Compared from the same source: Dijkstra's runs from the goal cell's centre.
            centre = q.lattice.centres([q.lattice.cell_of(*q.goal)])[0]
            same = fmm_field(q._replace(goal=(float(centre[0]), float(centre[1]))))
            extras["difference"].extend(field_difference(nav, same, q.cell).tolist())
        d = np.diff(route.points[-2:], axis=0)[0]
        for method, planner in (("ompl-rs", None), ("ompl-rs-connect", "RRTConnect")):
            if skipped[method] is None:
                res = plan_ompl(q, radius, math.atan2(d[1], d[0]), planner=planner)
                out[method].append(measure(q, res, ref, radius))
        if skipped["rsplan-route"] is None:
            res = plan_rsplan_route(q, route, radius)
            out["rsplan-route"].append(measure(q, res, ref, radius))
    summaries = [
        MethodSummary(
            source,
            m,
            solvable,
            out[m],
            None if skipped[m] is None else f"{skipped[m]} is not installed",
        )
        for m in METHODS
    ]
    return summaries, extras


# ------------------------------------------------------------------------ the bench
def _pct(values: Sequence[float], p: float) -> float:
    return float(np.percentile(values, p)) if len(values) else math.nan


def summary_rows(s: MethodSummary) -> list[tuple[str, float, str]]:
    """``carnav bench`` rows of one method on one source."""
    name = f"{s.source} {s.method}"
    if s.skipped is not None:
        why = f"{s.skipped} (pip install 'carnav[planning-peers]')"
        return [(f"{name}: skipped, {why}", math.nan, "")]
    ms = [1e3 * o.seconds for o in s.outcomes]
    ok = [o for o in s.outcomes if o.success]
    rows = [
        (f"{name} time median", _pct(ms, 50), "ms"),
        (f"{name} time p99", _pct(ms, 99), "ms"),
        (f"{name} cpu time median", _pct([1e3 * o.cpu_seconds for o in s.outcomes], 50), "ms"),
        (f"{name} success ({s.queries} queries)", 100.0 * len(ok) / max(s.queries, 1), "%"),
    ]
    if s.method == "dijkstra":  # the reference: always found, length ratio 1
        return rows
    rows += [
        (f"{name} found", 100.0 * sum(o.found for o in s.outcomes) / max(s.queries, 1), "%"),
        (f"{name} length / dijkstra median", _pct([o.length_ratio for o in ok], 50), "x"),
        (f"{name} length / dijkstra max", _pct([o.length_ratio for o in ok], 100), "x"),
    ]
    if s.method in HEADING_METHODS:
        cusps = [o.cusps for o in ok]
        rows += [
            (f"{name} cusps median", _pct(cusps, 50), "reversals"),
            (f"{name} cusps max", _pct(cusps, 100), "reversals"),
            (
                f"{name} within turning radius",
                100.0 * sum(o.radius_ok for o in ok) / max(len(ok), 1),
                "% of paths",
            ),
        ]
    return rows


def fmm_rows(source: str, extras: dict[str, list[float]]) -> list[tuple[str, float, str]]:
    """The FMM field rows: solve time and the difference from the Dijkstra field."""
    if not extras["field_ms"]:
        return []
    diff = np.asarray(extras["difference"])
    return [
        (f"{source} fmm field solve median", _pct(extras["field_ms"], 50), "ms"),
        (f"{source} fmm field solve p99", _pct(extras["field_ms"], 99), "ms"),
        (f"{source} (dijkstra - fmm) / fmm median", 100 * _pct(diff, 50), "%"),
        (f"{source} (dijkstra - fmm) / fmm p99", 100 * _pct(diff, 99), "%"),
        (f"{source} (dijkstra - fmm) / fmm min", 100 * _pct(diff, 0), "%"),
    ]


def collect(quick: bool) -> list[tuple[str, list[MethodSummary], dict[str, list[float]]]]:
    """Run every method on the ground-truth and the sensor-map queries."""
    vehicle = VehicleParams()
    radius = turning_radius(vehicle)
    seeds = range(2) if quick else range(4)
    diffs = (0.5,) if quick else (0.0, 0.5, 1.0)
    gt = [
        q
        for scenario in ("random", "trap")
        for q in ground_truth_queries(scenario, diffs, seeds, 0.5 * vehicle.width)
    ]
    cases = [
        (scenario, {"difficulty": 0.5}, seed)
        for scenario in ("random", "trap")
        for seed in range(1 if quick else 2)
    ]
    sensor, _ = sensor_queries(cases, every=30, max_steps=200 if quick else 600)
    warm = gt[:1]  # compile the numba kernels outside the timings
    run_methods(warm, radius, repeats=1)
    out = []
    for queries in (gt, sensor):
        if queries:
            summaries, extras = run_methods(queries, radius, repeats=1 if quick else 3)
            out.append((queries[0].source, summaries, extras))
    return out


def bench(quick: bool) -> list[tuple[str, float, str]]:
    """Rows for ``carnav bench`` (see the module docstring)."""
    rows: list[tuple[str, float, str]] = []
    for source, summaries, extras in collect(quick):
        for s in summaries:
            rows += summary_rows(s)
        rows += fmm_rows(source, extras)
    return rows


def markdown_table(collected: Sequence[tuple[str, list[MethodSummary], dict]]) -> str:
    """The comparison as a markdown table (docs/ALGORITHMS.md §6.7)."""
    head = (
        "| queries | method | time median / p99 [ms] | CPU median / p99 [ms] | success (found) "
        "| length / Dijkstra median (max) | cusps median (max) | within R |\n"
        "|---|---|---|---|---|---|---|---|"
    )
    lines = [head]
    for source, summaries, _ in collected:
        for s in summaries:
            if s.skipped is not None:
                lines.append(f"| {source} | {s.method} | skipped: {s.skipped} | | | | | |")
                continue
            ms = [1e3 * o.seconds for o in s.outcomes]
            cpu = [1e3 * o.cpu_seconds for o in s.outcomes]
            ok = [o for o in s.outcomes if o.success]
            found = sum(o.found for o in s.outcomes)
            ratios = [o.length_ratio for o in ok]
            heading = s.method in HEADING_METHODS
            cusps = [o.cusps for o in ok]
            cusp_cell = f"{_pct(cusps, 50):.0f} ({_pct(cusps, 100):.0f})" if heading else "–"
            within = f"{sum(o.radius_ok for o in ok)}/{len(ok)}" if heading else "–"
            lines.append(
                f"| {source} ({s.queries}) | {s.method} | {_pct(ms, 50):.2f} / "
                f"{_pct(ms, 99):.2f} | {_pct(cpu, 50):.2f} / {_pct(cpu, 99):.2f} | "
                f"{len(ok)}/{s.queries} ({found}) | {_pct(ratios, 50):.3f} "
                f"({_pct(ratios, 100):.3f}) | {cusp_cell} | {within} |"
            )
    return "\n".join(lines)


def _main(print_fn: Callable[[str], None] = print) -> None:
    collected = collect(False)
    print_fn(markdown_table(collected))
    for source, _, extras in collected:
        for name, value, unit in fmm_rows(source, extras):
            print_fn(f"{name}: {value:.3f} {unit}")


if __name__ == "__main__":
    _main()
