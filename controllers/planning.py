"""The global layer: a route on the sensor-built map (docs/ALGORITHMS.md §6.1).

The planner reads the observation's ``map``: a world-aligned window of the global
occupancy grid, uint8 ``round(255·P)`` (0 also where never seen), row = +y (north),
column = +x (east), one grid cell per pixel, its lower-left corner on the grid's lattice.
Positions are metres in that window's frame (origin at its lower-left corner).

One plan (:meth:`RoutePlanner.plan`):

1. Obstacle cells ``P ≥ τ`` (unknown cells are free: optimistic), minus the discs of
   moving tracks (the local layer handles those).
2. Inflation (:func:`carnav_env.pathfinding.step_costs`): impassable within
   ``lethal_radius`` = half the car's width plus ``lethal_margin`` of an obstacle cell's
   centre, a quadratic extra cost per metre out to ``soft_radius``.
   Behind the car a rear cost; where that lies behind the start pose too (the laser has
   never looked there: the map's 0 is never seen, not free), a larger one off the band
   the car's body sweeps reversing straight back.
3. A* over the 8-connected cells (:func:`carnav_env.pathfinding.astar`, optimal like
   Dijkstra's navigation function) from the car's cell to the goal's cell (or, for a goal
   beyond the window, to the border cells, each with its straight-line distance to the
   goal; for a goal inside the inflation, to the passable cells next to it), pulled taut
   by line of sight through the cells ``taut_margin`` beyond the impassable zone (nearer
   to obstacles the cell chain stays, which the soft cost keeps off them). A car inside
   the inflation (close to an obstacle) starts from the passable cells within
   ``escape_radius``, each weighted by ``escape_weight`` times its distance.

The result is a :class:`Route`: a polyline from the car to the goal (or to the window's
border), or no route with the reason (target enclosed by the known map, target inside
an obstacle). :meth:`RoutePlanner.first_contact` tells whether a new obstacle has come
too close to a route since it was planned.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from carnav_env import pathfinding as pf
from carnav_env.config import VehicleParams
from carnav_env.validate import integer, non_negative, positive

ROUTE_OK = 0
"""Route status: a route to the goal (or to the window's border towards it)."""
NO_ROUTE = 1
"""Route status: the known map encloses the target (or the car)."""
GOAL_BLOCKED = 2
"""Route status: the target lies in an obstacle cell."""

STATUS_NAMES = {ROUTE_OK: "ok", NO_ROUTE: "no-route", GOAL_BLOCKED: "goal-blocked"}
"""Readable names of the route statuses."""


@dataclass(frozen=True)
class RoutePlannerConfig:
    """Inflation and search settings of the route planner."""

    lethal_margin: float = 0.45
    """Added to half the car's width for the impassable radius about obstacle-cell
    centres [m]; covers the cell's half-width (the obstacle may lie anywhere in it)."""
    soft_radius: float = 2.0
    """Distance to obstacle-cell centres out to which crossing a cell costs extra [m]."""
    soft_weight: float = 8.0
    """Extra cost per metre next to the impassable zone (falls quadratically to 0)."""
    escape_radius: float = 2.5
    """From inside the impassable zone, look this far for a passable cell [m]."""
    escape_weight: float = 3.0
    """Cost per metre of the escape leg relative to free space."""
    taut_margin: float = 0.5
    """The route is pulled taut (line of sight) only through cells this far beyond the
    impassable radius [m]; nearer to obstacles it keeps the search's cell chain, which the
    soft cost holds away from them (a taut route would graze the impassable zone)."""
    max_vertices: int = 128
    """Longest route kept [vertices]; a longer one is cut (replanning extends it)."""
    rear_radius: float = 6.0
    """Cells behind the car (beyond ``rear_offset``) and within this distance of it cost
    extra [m]: the 180° laser has not seen them, so a route prefers to leave forwards and
    reverses only where it must (a dead end, a pocket deeper than the turning circle)."""
    rear_offset: float = 0.4
    """Distance behind the car centre where the extra cost begins [m]."""
    rear_penalty: float = 4.0
    """Extra cost per metre behind the car."""
    blind_band: float = 0.4
    """Half-width of the band straight behind the car (along its axis) that a reversal
    may use at ``rear_penalty`` alone [m]; half the car's width by default."""
    blind_penalty: float = 16.0
    """Further cost per metre behind the car (within ``rear_radius``) outside
    ``blind_band``, where those cells also lie behind the start pose (``plan``'s
    ``blind_from``): never seen by the 180° laser (the window's 0 there cannot be told
    from seen free) and without returns for the local layer now. A reversal so goes
    straight back (through the band the car's own body sweeps) rather than cutting
    across them, and these cells stop the route being pulled taut. 0: off."""

    def __post_init__(self) -> None:
        o = type(self).__name__
        non_negative(o, lethal_margin=self.lethal_margin, soft_weight=self.soft_weight)
        non_negative(o, rear_radius=self.rear_radius, rear_offset=self.rear_offset)
        non_negative(o, rear_penalty=self.rear_penalty, taut_margin=self.taut_margin)
        non_negative(o, blind_band=self.blind_band, blind_penalty=self.blind_penalty)
        positive(o, soft_radius=self.soft_radius, escape_radius=self.escape_radius)
        positive(o, escape_weight=self.escape_weight)
        integer(o, "max_vertices", self.max_vertices, 2)


class Route(NamedTuple):
    """A planned route in the map window's frame."""

    points: NDArray[np.float64]
    """``(k, 2)`` vertices [m] from the car's position to the goal (or the window border);
    empty without a route."""
    status: int
    """:data:`ROUTE_OK`, :data:`NO_ROUTE` or :data:`GOAL_BLOCKED`."""
    reaches_goal: bool
    """Whether the last vertex is the goal (else it lies on the window's border)."""
    cost: float
    """Cost-to-go at the car's position [m weighted by the step costs]; ``inf`` without."""


class RoutePlanner:
    """Plans routes on map windows (see the module docstring).

    Args:
        config: Inflation and search settings.
        vehicle: The car (its width sets the impassable radius).
        cell: Map cell [m].
        threshold: Obstacle byte ``round(255·τ)``.
    """

    def __init__(
        self, config: RoutePlannerConfig, vehicle: VehicleParams, cell: float, threshold: int
    ) -> None:
        self.config = config
        self.cell = float(cell)
        self.threshold = int(threshold)
        self.lethal_radius = 0.5 * vehicle.width + config.lethal_margin
        self.soft_radius = max(config.soft_radius, self.lethal_radius)
        # A route's links pass through cells whose centres are farther than the lethal
        # radius from every obstacle centre, so its points are at least this far away.
        self.contact_radius = max(self.lethal_radius - 0.5 * math.sqrt(2.0) * self.cell, 0.0)

    def lattice(self, map_window: NDArray) -> pf.Lattice:
        """The window's lattice (origin at its lower-left corner)."""
        ny, nx = np.shape(map_window)[-2:]
        return pf.Lattice(0.0, 0.0, self.cell, int(nx), int(ny))

    def occupied(self, map_window: NDArray, clear: ArrayLike = ()) -> NDArray[np.bool_]:
        """Obstacle cells ``P ≥ τ`` of the window, without the discs ``clear`` (x, y, r)."""
        img = np.asarray(map_window).reshape(np.shape(map_window)[-2:])
        occ = img >= self.threshold
        self.clear_discs(occ, clear)
        return occ

    def clear_discs(self, occupied: NDArray[np.bool_], clear: ArrayLike) -> None:
        """Unmark, in place, the cells within a cell of the discs ``clear`` (x, y, r) [m]."""
        discs = np.asarray(clear, dtype=np.float64).reshape(-1, 3)
        if len(discs):
            c = self.cell
            ys = (np.arange(occupied.shape[0]) + 0.5) * c
            xs = (np.arange(occupied.shape[1]) + 0.5) * c
            for x, y, r in discs:
                rr = r + c
                rows = (ys >= y - rr) & (ys <= y + rr)
                cols = (xs >= x - rr) & (xs <= x + rr)
                if rows.any() and cols.any():
                    sub = np.ix_(rows, cols)
                    inside = (ys[rows, None] - y) ** 2 + (xs[None, cols] - x) ** 2 <= rr * rr
                    occupied[sub] &= ~inside

    def plan(
        self,
        map_window: NDArray,
        start: tuple[float, float],
        goal: tuple[float, float],
        clear: ArrayLike = (),
        heading: float | None = None,
        occupied: NDArray[np.bool_] | None = None,
        blind_from: tuple[float, float, float] | None = None,
    ) -> Route:
        """Plan a route from ``start`` to ``goal`` on one map window.

        Args:
            map_window: ``(M, M)`` or ``(1, M, M)`` uint8 map (see the module docstring).
            start: Car centre (x, y) in the window's frame [m].
            goal: Target (x, y) in the window's frame [m]; may lie beyond the window.
            heading: The car's heading θ [rad]: cells behind it cost extra (see
                ``rear_penalty``); ``None``: no such cost.
            occupied: The window's obstacle cells if already computed
                (:meth:`occupied` with ``clear``); then ``clear`` is not used.
            blind_from: A pose (x, y, θ) [m, rad] (the episode's start) behind whose
                scanner line the laser has never looked: there, with ``heading``, the
                cells behind the car off its axis cost ``blind_penalty`` more.
            clear: ``(n, 3)`` discs (x, y, radius) [m] whose cells are not obstacles
                (moving tracks).

        Returns:
            :class:`Route`.
        """
        cfg = self.config
        lat = self.lattice(map_window)
        occ = self.occupied(map_window, clear) if occupied is None else occupied
        gr, gc = lat.cell_of(*goal)
        inside = lat.contains(gr, gc)
        if inside and occ[gr, gc]:
            return Route(np.zeros((0, 2)), GOAL_BLOCKED, False, math.inf)
        distance = pf.obstacle_distance(occ, self.cell)
        cost = pf.step_costs(
            distance,
            self.lethal_radius,
            self.soft_radius,
            cfg.soft_weight,
        )
        blind = None
        if heading is not None and cfg.rear_radius > 0:
            blind = self._add_rear_cost(cost, start, heading, blind_from)
        passable = np.isfinite(cost)
        if not inside:
            terminals = pf.border_sources(lat, goal, passable)
        elif passable[gr, gc]:
            centre = lat.centres([(gr, gc)])[0]
            terminals = np.array([[gr, gc, math.dist(centre, goal)]])
        else:
            terminals = self._near_goal(lat, passable, goal)
        sr, sc = lat.cell_of(*start)
        sr, sc = min(max(sr, 0), lat.ny - 1), min(max(sc, 0), lat.nx - 1)
        escaping = not passable[sr, sc]
        starts = self._escape_cells(lat, passable, start) if escaping else [(sr, sc, 0.0)]
        found = pf.astar(cost, lat, starts, terminals, goal)
        if len(found.cells) == 0:
            return Route(np.zeros((0, 2)), NO_ROUTE, False, math.inf)
        # Pulled taut only where the straight links keep taut_margin beyond the impassable
        # zone: elsewhere the chain (which the soft cost kept off obstacles) stays as it is.
        taut_blocked = distance <= self.lethal_radius + cfg.taut_margin
        if blind is not None:
            taut_blocked |= blind
        pts = lat.centres(pf.shortcut(taut_blocked | ~passable, found.cells))
        if escaping:
            pts = np.vstack([start, pts])
        else:
            pts[0] = start  # the car lies in the route's first cell
        if inside and tuple(found.cells[-1]) == (gr, gc) and len(pts) > 1:
            pts[-1] = goal  # the goal lies in the route's last cell
        elif inside:
            pts = np.vstack([pts, goal])  # (also when the car is in the goal's cell)
        whole = len(pts) <= cfg.max_vertices
        return Route(pts[: cfg.max_vertices], ROUTE_OK, bool(inside and whole), found.cost)

    def first_contact(
        self,
        occupied: NDArray[np.bool_],
        points: ArrayLike,
        skip: float = 1.0,
        radius: float | None = None,
    ) -> float:
        """Arc length [m] where a polyline first comes too close to an obstacle cell, or −1.

        "Too close" defaults to nearer than any freshly planned route comes
        (:attr:`contact_radius`), so on a route only obstacles seen after the plan count;
        the first ``skip`` metres (where the car is) are not checked.

        Args:
            occupied: The window's obstacle cells (:meth:`occupied`).
            points: ``(n, 2)`` polyline in the window's frame [m].
            skip: Unchecked head of the polyline [m].
            radius: Contact radius [m]; default :attr:`contact_radius`.
        """
        r = self.contact_radius if radius is None else radius
        lat = pf.Lattice(0.0, 0.0, self.cell, occupied.shape[1], occupied.shape[0])
        return pf.first_contact(occupied, lat, points, r, skip)

    def _add_rear_cost(
        self,
        cost: NDArray[np.float64],
        start: tuple[float, float],
        heading: float,
        blind_from: tuple[float, float, float] | None,
    ) -> NDArray[np.bool_] | None:
        """Add the rear and blind-sector costs within ``rear_radius`` behind the car.

        Returns the window's blind-sector cells (those given ``blind_penalty``), or
        ``None`` when there are none.
        """
        cfg = self.config
        if cfg.rear_penalty <= 0 and (cfg.blind_penalty <= 0 or blind_from is None):
            return None
        r = int(math.ceil(cfg.rear_radius / self.cell))
        sr, sc = int(start[1] // self.cell), int(start[0] // self.cell)
        r0, r1 = max(sr - r, 0), min(sr + r + 1, cost.shape[0])
        c0, c1 = max(sc - r, 0), min(sc + r + 1, cost.shape[1])
        if r0 >= r1 or c0 >= c1:
            return None
        dy = (np.arange(r0, r1) + 0.5)[:, None] * self.cell - start[1]
        dx = (np.arange(c0, c1) + 0.5)[None, :] * self.cell - start[0]
        ct, st = math.cos(heading), math.sin(heading)
        rear = (dx * ct + dy * st < -cfg.rear_offset) & (dx * dx + dy * dy <= cfg.rear_radius**2)
        cost[r0:r1, c0:c1] += np.where(rear, cfg.rear_penalty, 0.0)
        if cfg.blind_penalty <= 0 or blind_from is None:
            return None
        side = rear & (np.abs(dy * ct - dx * st) > cfg.blind_band)
        bx, by, bt = blind_from  # behind the start pose's scanner line (never looked at)
        ex, ey = dx + (start[0] - bx), dy + (start[1] - by)
        side &= ex * math.cos(bt) + ey * math.sin(bt) < -cfg.rear_offset
        cost[r0:r1, c0:c1] += np.where(side, cfg.blind_penalty, 0.0)
        blind = np.zeros(cost.shape, dtype=bool)
        blind[r0:r1, c0:c1] = side
        return blind

    def _near_goal(
        self, lat: pf.Lattice, passable: NDArray[np.bool_], goal: tuple[float, float]
    ) -> NDArray[np.float64]:
        """Passable cells near a goal inside the inflation, valued by their distance to it."""
        return self._passable_within(lat, passable, goal, self.lethal_radius + self.cell)

    def _escape_cells(
        self, lat: pf.Lattice, passable: NDArray[np.bool_], start: tuple[float, float]
    ) -> NDArray[np.float64]:
        """Passable cells within ``escape_radius``, valued ``escape_weight`` × their distance."""
        cfg = self.config
        cells = self._passable_within(lat, passable, start, cfg.escape_radius)
        cells[:, 2] *= cfg.escape_weight
        return cells

    def _passable_within(
        self,
        lat: pf.Lattice,
        passable: NDArray[np.bool_],
        centre: tuple[float, float],
        radius: float,
    ) -> NDArray[np.float64]:
        """``(row, col, distance)`` of the passable cells whose centres are within ``radius``."""
        r = int(math.ceil(radius / self.cell))
        cr, cc = lat.cell_of(*centre)
        rows, cols = np.mgrid[cr - r : cr + r + 1, cc - r : cc + r + 1]
        rows, cols = rows.ravel(), cols.ravel()
        ok = (rows >= 0) & (rows < lat.ny) & (cols >= 0) & (cols < lat.nx)
        rows, cols = rows[ok], cols[ok]
        ok = passable[rows, cols]
        rows, cols = rows[ok], cols[ok]
        xy = lat.centres(np.column_stack((rows, cols)))
        d = np.hypot(xy[:, 0] - centre[0], xy[:, 1] - centre[1])
        keep = d <= radius
        return np.column_stack((rows[keep], cols[keep], d[keep]))


__all__ = [
    "ROUTE_OK",
    "NO_ROUTE",
    "GOAL_BLOCKED",
    "STATUS_NAMES",
    "RoutePlannerConfig",
    "Route",
    "RoutePlanner",
]
