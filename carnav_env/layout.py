"""One episode's world (docs/ALGORITHMS.md §5): the :class:`Layout` a scenario samples.

World frame: x east, y north, heading counter-clockwise from +x; metres, radians.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from carnav_env.missions.model import Mission
from carnav_env.motion import Motion
from carnav_env.raycast import WorldGeometry
from carnav_env.validate import check


def box_polygon(cx: float, cy: float, sx: float, sy: float, angle: float = 0.0) -> NDArray:
    """Counter-clockwise vertices (4, 2) of an sx × sy box centred at (cx, cy), rotated by angle."""
    hx, hy = 0.5 * sx, 0.5 * sy
    local = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
    c, s = math.cos(angle), math.sin(angle)
    return local @ np.array([[c, s], [-s, c]]) + np.array([cx, cy])


def _polygon_edges(poly: NDArray) -> NDArray:
    return np.hstack([poly, np.roll(poly, -1, axis=0)])


@dataclass(frozen=True, eq=False)
class Mover:
    """A moving obstacle: a disc (``radius``) or an axis-aligned-at-rest box (``size``).

    Its centre follows ``motion``; a box keeps the fixed orientation ``angle``.
    """

    motion: Motion
    radius: float = 0.0
    """Disc radius [m]; 0 for a box."""
    size: tuple[float, float] = (0.0, 0.0)
    """Box size (sx, sy) [m]; zeros for a disc."""
    angle: float = 0.0
    """Box orientation [rad]."""

    def __post_init__(self) -> None:
        is_disc = self.radius > 0
        is_box = self.size[0] > 0 and self.size[1] > 0
        why = f"give either radius > 0 (disc) or size > 0 (box), not both (size={self.size!r})"
        check(is_disc != is_box, "Mover", "radius", self.radius, why)

    @property
    def is_disc(self) -> bool:
        """Whether this mover is a disc."""
        return self.radius > 0

    def polygon_at(self, centre: NDArray) -> NDArray:
        """Box vertices (4, 2) for a centre position."""
        return box_polygon(float(centre[0]), float(centre[1]), *self.size, self.angle)


@dataclass(frozen=True, eq=False)
class Layout:
    """One episode's world: obstacles, start pose and target.

    Attributes:
        circles: ``(N, 3)`` discs ``[cx, cy, r]`` [m].
        polygons: Convex polygons, each ``(K, 2)`` counter-clockwise vertices [m].
        start: Car-centre start pose (x [m], y [m], θ [rad]); steering starts at 0.
        target: Target position (x, y) [m].
        bounds: Arena (x_min, y_min, x_max, y_max) [m]; walls stand here when enabled.
        walls: Whether this scenario puts boundary walls on the arena by default.
        movers: Moving obstacles (issue: dynamic worlds); their position at the
            episode's simulated time t comes from their motion.
        target_motion: Motion of the target, or ``None`` for a fixed ``target``.
        mission: The GPS waypoint mission of a ``mission`` scenario (then ``target`` is
            its first waypoint, and the env moves the goal from waypoint to waypoint),
            or ``None`` for a single target.
        time_limit: Simulated time after which the env truncates the episode [s], or
            ``None`` for none of its own (the registered step limit applies).
        fence_margin: The env ends the episode when the estimated car centre lies less
            than this far inside the mission's geofence [m].
    """

    circles: NDArray[np.float64]
    polygons: tuple[NDArray[np.float64], ...]
    start: tuple[float, float, float]
    target: tuple[float, float]
    bounds: tuple[float, float, float, float]
    walls: bool = False
    movers: tuple[Mover, ...] = ()
    target_motion: Motion | None = None
    mission: Mission | None = None
    time_limit: float | None = None
    fence_margin: float = 0.0

    def __post_init__(self) -> None:
        circles = np.asarray(self.circles, dtype=np.float64).reshape(-1, 3)
        object.__setattr__(self, "circles", circles)
        polys = tuple(np.asarray(p, dtype=np.float64).reshape(-1, 2) for p in self.polygons)
        for i, p in enumerate(polys):
            check(p.shape[0] >= 3, "Layout", f"polygons[{i}]", p.tolist(), "needs >= 3 vertices")
            area2 = float(np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1]))
            check(area2 > 0, "Layout", f"polygons[{i}]", p.tolist(), "must be counter-clockwise")
        object.__setattr__(self, "polygons", polys)
        x0, y0, x1, y1 = self.bounds
        ok = x1 > x0 and y1 > y0
        check(ok, "Layout", "bounds", self.bounds, "must be (x_min, y_min, x_max, y_max)")

    def wall_segments(self) -> NDArray[np.float64]:
        """The four boundary-wall segments (4, 4) on :attr:`bounds`."""
        x0, y0, x1, y1 = self.bounds
        return _polygon_edges(np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]]))

    def geometry(self, walls: bool | None = None) -> WorldGeometry:
        """Ray-casting primitives: the discs, every polygon edge and (optionally) the walls."""
        walls = self.walls if walls is None else walls
        segs = [_polygon_edges(p) for p in self.polygons]
        if walls:
            segs.append(self.wall_segments())
        segments = np.vstack(segs) if segs else np.zeros((0, 4))
        return WorldGeometry(self.circles, segments)

    @property
    def is_dynamic(self) -> bool:
        """Whether anything moves (obstacles or the target)."""
        return bool(self.movers) or self.target_motion is not None

    def target_at(self, t: float) -> NDArray[np.float64]:
        """Target position at time t [m]."""
        if self.target_motion is None:
            return np.asarray(self.target, dtype=np.float64)
        return self.target_motion.position(t)

    def target_velocity_at(self, t: float) -> NDArray[np.float64]:
        """Target velocity at time t [m/s]."""
        if self.target_motion is None:
            return np.zeros(2)
        return self.target_motion.velocity(t)

    def mover_centres(self, t: ArrayLike) -> NDArray[np.float64]:
        """Centres of all movers at time(s) t: ``(..., n_movers, 2)`` [m]."""
        t = np.asarray(t, dtype=np.float64)
        if not self.movers:
            return np.zeros(t.shape + (0, 2))
        return np.stack([m.motion.position(t) for m in self.movers], axis=-2)

    def geometry_at(self, t: float, static: WorldGeometry) -> WorldGeometry:
        """``static`` geometry plus the movers at time t (for the lidar)."""
        if not self.movers:
            return static
        centres = self.mover_centres(t)
        circles = [static.circles]
        segs = [static.segments]
        for m, c in zip(self.movers, centres, strict=True):
            if m.is_disc:
                circles.append(np.array([[c[0], c[1], m.radius]]))
            else:
                segs.append(_polygon_edges(m.polygon_at(c)))
        return WorldGeometry(np.vstack(circles), np.vstack(segs))


class Scenario(Protocol):
    """Anything that samples a :class:`Layout` from a random generator."""

    def sample(self, rng: np.random.Generator) -> Layout:
        """Draw one layout."""
        ...


__all__ = ["Layout", "Mover", "Scenario", "box_polygon"]
