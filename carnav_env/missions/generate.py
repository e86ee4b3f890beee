"""Seeded random missions, and seeded clutter along their legs (tangent-plane metres).

:class:`MissionGenerator` draws a route from the generator passed in: a start at the
origin, then 5–10 waypoints whose legs add up to 300–1,000 m, the heading turning by a
bounded angle at each waypoint, and a convex fence a margin away from the route.

:class:`Clutter` places discs and boxes along a route's legs. It keeps every obstacle
``clearance`` from each waypoint and the start, and ``passage`` from every other obstacle
and from the fence. The obstacles, grown by half a passage, are then disjoint discs inside
the fence shrunk by half a passage, and a convex region minus disjoint discs is connected:
a robot narrower than the passage can always drive from any waypoint to the next.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from carnav_env.missions.geofence import Geofence
from carnav_env.missions.model import DEFAULT_ACCEPTANCE_RADIUS, GeoPoint, Mission
from carnav_env.validate import check, in_range, integer, non_negative, positive

PAPER_ORIGIN: tuple[float, float, float] = (14.0360, 100.7280, 2.0)
"""The paper's test site in Pathum Thani, Thailand (lat [deg], lon [deg], height [m])."""


def convex_hull(points: ArrayLike) -> NDArray[np.float64]:
    """Counter-clockwise convex hull ``(K, 2)`` of ``(N, 2)`` points (Andrew's monotone chain)."""
    p = np.unique(np.asarray(points, dtype=np.float64).reshape(-1, 2), axis=0)
    if len(p) < 3:
        return p

    def half(pts: NDArray) -> list:
        out: list = []
        for q in pts:
            while len(out) >= 2:
                (ax, ay), (bx, by) = out[-2], out[-1]
                if (bx - ax) * (q[1] - ay) - (by - ay) * (q[0] - ax) > 0:
                    break
                out.pop()
            out.append(q)
        return out

    lower, upper = half(p), half(p[::-1])
    return np.array(lower[:-1] + upper[:-1])


def grown_hull(points: ArrayLike, margin: float, sides: int = 16) -> NDArray[np.float64]:
    """A convex polygon holding every point of the hull of ``points`` ``margin`` inside.

    The hull of the points, each replaced by a regular ``sides``-gon circumscribing a disc
    of radius ``margin``.
    """
    a = 2 * math.pi * np.arange(sides) / sides
    r = margin / math.cos(math.pi / sides)
    ring = r * np.column_stack([np.cos(a), np.sin(a)])
    p = np.asarray(points, dtype=np.float64).reshape(-1, 1, 2)
    return convex_hull((p + ring[None]).reshape(-1, 2))


@dataclass(frozen=True)
class MissionGenerator:
    """Seeded random missions: a start at the origin and waypoints with bounded turns."""

    min_waypoints: int = 5
    """Fewest waypoints (the start not counted)."""
    max_waypoints: int = 10
    """Most waypoints."""
    min_length: float = 300.0
    """Shortest total length, start to last waypoint [m]."""
    max_length: float = 1000.0
    """Longest total length [m]."""
    max_turn: float = math.radians(100.0)
    """Largest heading change at a waypoint [rad]."""
    min_leg_fraction: float = 0.5
    """Every leg is at least this fraction of the mean leg, in (0, 1]."""
    acceptance_radius: float = DEFAULT_ACCEPTANCE_RADIUS
    """Acceptance radius of every waypoint [m]."""
    fence_margin: float | None = 30.0
    """Fence a convex polygon this far round the route [m]; ``None`` for no fence."""
    origin: tuple[float, float, float] = PAPER_ORIGIN
    """Tangent-plane origin and start (lat [deg], lon [deg], height [m])."""
    random_origin: bool = False
    """Draw the origin uniformly over latitudes within ±60° and all longitudes instead."""

    def __post_init__(self) -> None:
        o = type(self).__name__
        integer(o, "min_waypoints", self.min_waypoints, 1)
        integer(o, "max_waypoints", self.max_waypoints, self.min_waypoints)
        positive(o, min_length=self.min_length, acceptance_radius=self.acceptance_radius)
        positive(o, max_length=self.max_length)
        check(
            self.max_length >= self.min_length,
            o,
            "max_length",
            self.max_length,
            f"must be >= min_length={self.min_length}",
        )
        in_range(o, "max_turn", self.max_turn, 0.0, math.pi)
        in_range(o, "min_leg_fraction", self.min_leg_fraction, 0.0, 1.0, include_lo=False)
        shortest = self.min_leg_fraction * self.min_length / self.max_waypoints
        check(
            shortest >= self.acceptance_radius,
            o,
            "acceptance_radius",
            self.acceptance_radius,
            f"must not exceed the shortest possible leg, {shortest:g} m",
        )
        if self.fence_margin is not None:
            positive(o, fence_margin=self.fence_margin)
        check(
            isinstance(self.random_origin, bool),
            o,
            "random_origin",
            self.random_origin,
            "must be a bool",
        )
        GeoPoint(*self.origin)  # validates the origin

    def sample(self, rng: np.random.Generator) -> Mission:
        """Draw one mission; all draws come from ``rng``."""
        n = int(rng.integers(self.min_waypoints, self.max_waypoints + 1))
        total = rng.uniform(self.min_length, self.max_length)
        f = self.min_leg_fraction
        legs = total * (f / n + (1.0 - f) * rng.dirichlet(np.full(n, 2.0)))
        course = rng.uniform(-math.pi, math.pi)
        turns = np.concatenate([[course], rng.uniform(-self.max_turn, self.max_turn, n - 1)])
        heading = np.cumsum(turns)
        steps = legs[:, None] * np.column_stack([np.cos(heading), np.sin(heading)])
        xy = np.cumsum(steps, axis=0)
        origin = self.origin
        if self.random_origin:
            origin = (float(rng.uniform(-60.0, 60.0)), float(rng.uniform(-180.0, 180.0)), 0.0)
        fence = None
        if self.fence_margin is not None:
            fence = grown_hull(np.vstack([[0.0, 0.0], xy]), self.fence_margin)
        return Mission.from_xy(
            origin,
            xy,
            start_xy=(0.0, 0.0),
            fence_xy=fence,
            acceptance_radius=self.acceptance_radius,
            name=f"random-{n}wp-{total:.0f}m",
        )


@dataclass(frozen=True)
class Clutter:
    """Seeded discs and boxes along a route's legs that never close a leg off."""

    density: float = 3.0
    """Obstacles per 100 m of leg."""
    spread: float = 5.0
    """Standard deviation of an obstacle's offset from its leg [m]."""
    min_size: float = 0.4
    """Smallest disc radius, or half the smallest box side [m]."""
    max_size: float = 2.0
    """Largest disc radius, or half the largest box side [m]."""
    box_fraction: float = 0.4
    """Probability that an obstacle is a box, in [0, 1]."""
    clearance: float = 6.0
    """Least distance from an obstacle to a waypoint or the start [m]."""
    passage: float = 2.5
    """Least gap between two obstacles, and between an obstacle and the fence [m]."""
    attempts: int = 20
    """Draws per obstacle before it is left out."""

    def __post_init__(self) -> None:
        o = type(self).__name__
        non_negative(o, density=self.density, spread=self.spread, clearance=self.clearance)
        positive(o, min_size=self.min_size, passage=self.passage)
        positive(o, max_size=self.max_size)
        check(
            self.max_size >= self.min_size,
            o,
            "max_size",
            self.max_size,
            f"must be >= min_size={self.min_size}",
        )
        in_range(o, "box_fraction", self.box_fraction, 0.0, 1.0)
        check(
            self.clearance >= 0.5 * self.passage,
            o,
            "clearance",
            self.clearance,
            f"must be at least half the passage, {0.5 * self.passage:g} m",
        )
        integer(o, "attempts", self.attempts, 1)

    def place(
        self, rng: np.random.Generator, path_xy: ArrayLike, fence: Geofence | None = None
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Draw obstacles along the legs of ``path_xy`` (all draws from ``rng``).

        Args:
            rng: The random generator.
            path_xy: ``(m, 2)`` route in the tangent plane [m]: the start, then the waypoints.
            fence: Keep obstacles ``passage`` inside it, if given.

        Returns:
            ``circles`` ``(N, 3)`` rows ``[cx, cy, r]`` and ``boxes`` ``(M, 5)`` rows
            ``[cx, cy, sx, sy, angle]`` [m, rad] (sides sx, sy, rotated by angle).
        """
        path = np.asarray(path_xy, dtype=np.float64).reshape(-1, 2)
        centres: list[NDArray] = []
        reaches: list[float] = []
        circles: list[tuple[float, float, float]] = []
        boxes: list[tuple[float, float, float, float, float]] = []

        def gap_to_obstacles(c: NDArray) -> float:
            if not centres:
                return math.inf
            return float(np.min(np.hypot(*(np.array(centres) - c).T) - np.array(reaches)))

        for a, b in zip(path[:-1], path[1:], strict=True):
            leg = b - a
            length = float(np.hypot(*leg))
            if length == 0.0:
                continue
            u = leg / length
            normal = np.array([-u[1], u[0]])
            for _ in range(round(self.density * length / 100.0)):
                for _ in range(self.attempts):
                    c = a + rng.uniform(0.0, length) * u + rng.normal(0.0, self.spread) * normal
                    is_box = rng.random() < self.box_fraction
                    if is_box:
                        sx, sy = 2.0 * rng.uniform(self.min_size, self.max_size, 2)
                        angle = rng.uniform(0.0, math.pi)
                        reach = 0.5 * math.hypot(sx, sy)
                    else:
                        r = rng.uniform(self.min_size, self.max_size)
                        reach = r
                    if (
                        np.min(np.hypot(*(path - c).T)) - reach < self.clearance
                        or gap_to_obstacles(c) - reach < self.passage
                        or (fence is not None and fence.clearance(*c) - reach < self.passage)
                    ):
                        continue
                    centres.append(c)
                    reaches.append(reach)
                    if is_box:
                        boxes.append((float(c[0]), float(c[1]), float(sx), float(sy), float(angle)))
                    else:
                        circles.append((float(c[0]), float(c[1]), float(r)))
                    break
        return np.array(circles).reshape(-1, 3), np.array(boxes).reshape(-1, 5)


__all__ = ["PAPER_ORIGIN", "convex_hull", "grown_hull", "MissionGenerator", "Clutter"]
