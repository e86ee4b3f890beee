"""Named, seeded scenarios (ALGORITHMS §5) that produce obstacle layouts.

World frame: x east, y north, heading counter-clockwise from +x; metres, radians.
Every scenario is a frozen dataclass with ``sample(rng) -> Layout``; all random
draws come from the generator passed in (the env's ``np_random``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from carnav_env.motion import LinearMotion, Motion, PathMotion, random_walk
from carnav_env.pathfinding import shortest_path
from carnav_env.raycast import WorldGeometry
from carnav_env.validate import check, in_range, integer, is_number, positive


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
        if is_disc == is_box:
            raise ValueError(
                f"Mover: give either radius > 0 (disc) or size > 0 (box), got "
                f"radius={self.radius!r}, size={self.size!r}"
            )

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
    """

    circles: NDArray[np.float64]
    polygons: tuple[NDArray[np.float64], ...]
    start: tuple[float, float, float]
    target: tuple[float, float]
    bounds: tuple[float, float, float, float]
    walls: bool = False
    movers: tuple[Mover, ...] = ()
    target_motion: Motion | None = None

    def __post_init__(self) -> None:
        circles = np.asarray(self.circles, dtype=np.float64).reshape(-1, 3)
        object.__setattr__(self, "circles", circles)
        polys = tuple(np.asarray(p, dtype=np.float64).reshape(-1, 2) for p in self.polygons)
        for p in polys:
            if p.shape[0] < 3:
                raise ValueError(f"Layout.polygons: a polygon needs >= 3 vertices, got {p}")
            area2 = float(np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1]))
            if area2 <= 0:
                raise ValueError(f"Layout.polygons: vertices must be counter-clockwise, got {p}")
        object.__setattr__(self, "polygons", polys)
        x0, y0, x1, y1 = self.bounds
        if not (x1 > x0 and y1 > y0):
            raise ValueError(f"Layout.bounds={self.bounds} must be (x_min, y_min, x_max, y_max)")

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


@dataclass(frozen=True)
class PaperScenario:
    """Target seeking with two static discs (paper Fig. 8, ALGORITHMS §5.1)."""

    obstacle_radius: float = 1.0
    """Radius of both discs [m] (not stated in the paper; 0.5–3 m all work)."""

    def __post_init__(self) -> None:
        if not (self.obstacle_radius > 0 and math.isfinite(self.obstacle_radius)):
            raise ValueError(f"PaperScenario.obstacle_radius={self.obstacle_radius!r} must be > 0")

    def sample(self, rng: np.random.Generator) -> Layout:
        """The fixed layout (the rng is unused)."""
        r = self.obstacle_radius
        return Layout(
            circles=np.array([[6.0, 10.0, r], [20.0, 20.0, r]]),
            polygons=(),
            start=(0.0, 0.0, 0.0),
            target=(30.0, 30.0),
            bounds=(-5.0, -5.0, 35.0, 35.0),
        )


@dataclass(frozen=True)
class PaperDetectionScenario:
    """Obstacle-detection run of paper Figs. 6–7 (ALGORITHMS §5.2, its suggested layout).

    The robot drives along y = 50 from left to right; a disc of radius 4 at (45, 60)
    and a 6 × 4 rectangle with its lower-left corner at (60, 38) lie within 15 cells.
    """

    def sample(self, rng: np.random.Generator) -> Layout:
        """The fixed layout (the rng is unused)."""
        return Layout(
            circles=np.array([[45.0, 60.0, 4.0]]),
            polygons=(box_polygon(63.0, 40.0, 6.0, 4.0),),
            start=(10.0, 50.0, 0.0),
            target=(80.0, 50.0),
            bounds=(0.0, 0.0, 100.0, 100.0),
        )


@dataclass(frozen=True)
class ExperimentBoxScenario:
    """The paper's field experiment (§5.3) in the project frame.

    Start (0, 0) heading east, target (16, 0), a 0.6 m × 0.6 m box centred at
    (8, 0.5), slightly left of the route so the car swerves right (paper Fig. 11).
    """

    def sample(self, rng: np.random.Generator) -> Layout:
        """The fixed layout (the rng is unused)."""
        return Layout(
            circles=np.zeros((0, 3)),
            polygons=(box_polygon(8.0, 0.5, 0.6, 0.6),),
            start=(0.0, 0.0, 0.0),
            target=(16.0, 0.0),
            bounds=(-5.0, -10.0, 25.0, 10.0),
        )


@dataclass(frozen=True)
class EmptyScenario:
    """No obstacles: a target at a random distance and bearing ahead of the car."""

    min_distance: float = 5.0
    """Smallest start–target distance [m]."""
    max_distance: float = 15.0
    """Largest start–target distance [m]."""
    max_bearing: float = math.pi / 2
    """Largest |bearing| of the target seen from the start pose [rad]."""

    def __post_init__(self) -> None:
        if not (0 < self.min_distance <= self.max_distance):
            raise ValueError(
                f"EmptyScenario: need 0 < min_distance={self.min_distance!r} "
                f"<= max_distance={self.max_distance!r}"
            )
        if not (0 <= self.max_bearing <= math.pi):
            raise ValueError(f"EmptyScenario.max_bearing={self.max_bearing!r} must be in [0, π]")

    def sample(self, rng: np.random.Generator) -> Layout:
        """Start at the origin facing east; the target at a sampled distance and bearing."""
        d = rng.uniform(self.min_distance, self.max_distance)
        b = rng.uniform(-self.max_bearing, self.max_bearing)
        target = (d * math.cos(b), d * math.sin(b))
        m = self.max_distance + 5.0
        return Layout(np.zeros((0, 3)), (), (0.0, 0.0, 0.0), target, (-m, -m, m, m))


@dataclass(frozen=True)
class RandomScenario:
    """A seeded field of discs and boxes between a sampled start and target.

    ``difficulty`` in [0, 1] scales the number of obstacles (from ``min_obstacles``
    to ``max_obstacles``), their size and how tightly they gather around the
    straight start–target line. Obstacles never come within ``clearance`` of the
    start footprint or the target.
    """

    difficulty: float = 0.5
    """Difficulty knob in [0, 1]."""
    min_obstacles: int = 2
    """Obstacle count at difficulty 0."""
    max_obstacles: int = 12
    """Obstacle count at difficulty 1."""
    min_distance: float = 15.0
    """Smallest start–target distance [m]."""
    max_distance: float = 30.0
    """Largest start–target distance [m]."""
    box_fraction: float = 0.4
    """Probability that an obstacle is a box rather than a disc."""
    clearance: float = 2.5
    """Minimum gap between any obstacle and the start pose or the target [m]."""
    walls: bool = True
    """Put boundary walls round the arena."""

    def __post_init__(self) -> None:
        if not (0.0 <= self.difficulty <= 1.0):
            raise ValueError(f"RandomScenario.difficulty={self.difficulty!r} must be in [0, 1]")
        if not (0 <= self.min_obstacles <= self.max_obstacles):
            raise ValueError(
                f"RandomScenario: need 0 <= min_obstacles={self.min_obstacles!r} "
                f"<= max_obstacles={self.max_obstacles!r}"
            )
        if not (0 < self.min_distance <= self.max_distance):
            raise ValueError(
                f"RandomScenario: need 0 < min_distance={self.min_distance!r} "
                f"<= max_distance={self.max_distance!r}"
            )
        if not (0.0 <= self.box_fraction <= 1.0):
            raise ValueError(f"RandomScenario.box_fraction={self.box_fraction!r} must be in [0, 1]")
        if not (self.clearance >= 0):
            raise ValueError(f"RandomScenario.clearance={self.clearance!r} must be >= 0")

    def sample(self, rng: np.random.Generator) -> Layout:
        """Draw start, target and obstacles."""
        d = rng.uniform(self.min_distance, self.max_distance)
        course = rng.uniform(-math.pi, math.pi)
        start_heading = course + rng.uniform(-math.pi / 2, math.pi / 2)
        start = np.zeros(2)
        target = np.array([d * math.cos(course), d * math.sin(course)])
        n = round(self.min_obstacles + self.difficulty * (self.max_obstacles - self.min_obstacles))
        spread = 6.0 - 4.0 * self.difficulty  # lateral std of obstacles about the route [m]
        size_hi = 1.0 + 1.5 * self.difficulty
        circles: list[tuple[float, float, float]] = []
        polys: list[NDArray] = []
        u = target / d
        normal = np.array([-u[1], u[0]])
        attempts = 0
        while len(circles) + len(polys) < n and attempts < 50 * max(n, 1):
            attempts += 1
            along = rng.uniform(0.15, 0.85) * d
            across = rng.normal(0.0, spread)
            centre = start + along * u + across * normal
            is_box = rng.random() < self.box_fraction
            if is_box:
                sx, sy = rng.uniform(0.5, size_hi, 2) * 1.5
                angle = rng.uniform(0, math.pi)
                reach = 0.5 * math.hypot(sx, sy)
            else:
                r = rng.uniform(0.4, size_hi)
                reach = r
            if (
                np.linalg.norm(centre - start) - reach < self.clearance + 0.8
                or np.linalg.norm(centre - target) - reach < self.clearance
            ):
                continue
            if is_box:
                polys.append(box_polygon(centre[0], centre[1], sx, sy, angle))
            else:
                circles.append((centre[0], centre[1], r))
        lo = np.minimum(start, target) - 8.0
        hi = np.maximum(start, target) + 8.0
        return Layout(
            circles=np.array(circles).reshape(-1, 3),
            polygons=tuple(polys),
            start=(0.0, 0.0, float(start_heading)),
            target=(float(target[0]), float(target[1])),
            bounds=(float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])),
            walls=self.walls,
        )


@dataclass(frozen=True)
class CrossingScenario:
    """A car-sized box crosses the straight start–target route at constant speed.

    The crosser is timed to reach the route when a car driving straight at
    ``ego_speed`` would, give or take ``timing_jitter`` seconds, so a planner
    that ignores obstacle velocities is on a collision course.
    """

    route_length: float = 30.0
    """Start (0, 0) → target (route_length, 0) [m]."""
    crossing_x: tuple[float, float] = (10.0, 20.0)
    """Range of the x where the crosser meets the route [m]."""
    speed: tuple[float, float] = (0.6, 1.2)
    """Range of the crosser's speed [m/s]."""
    ego_speed: float = 2.0
    """Speed assumed for the timing [m/s]."""
    timing_jitter: float = 1.0
    """Uniform jitter of the meeting time [s]."""

    def sample(self, rng: np.random.Generator) -> Layout:
        """Draw the crossing point, speed, side and timing."""
        xc = rng.uniform(*self.crossing_x)
        v = rng.uniform(*self.speed)
        side = 1.0 if rng.random() < 0.5 else -1.0  # +1: comes from the right (south)
        t_meet = xc / self.ego_speed + rng.uniform(-self.timing_jitter, self.timing_jitter)
        origin = (xc, -side * v * t_meet)
        crosser = Mover(LinearMotion(origin, (0.0, side * v)), size=(1.2, 0.8), angle=math.pi / 2)
        L = self.route_length
        return Layout(
            circles=np.zeros((0, 3)),
            polygons=(),
            start=(0.0, 0.0, 0.0),
            target=(L, 0.0),
            bounds=(-5.0, -L / 2 - 5.0, L + 5.0, L / 2 + 5.0),
            movers=(crosser,),
        )


@dataclass(frozen=True)
class MovingTargetScenario:
    """An empty field with a target moving at constant speed (straight or patrolling)."""

    target_speed: float = 0.5
    """Target speed [m/s]."""
    start_distance: tuple[float, float] = (8.0, 15.0)
    """Range of the initial start–target distance [m]."""
    path: Literal["straight", "patrol"] = "straight"
    """``straight``: constant velocity; ``patrol``: back and forth along a random segment."""

    def sample(self, rng: np.random.Generator) -> Layout:
        """Draw the target's initial position and direction of motion."""
        d = rng.uniform(*self.start_distance)
        b = rng.uniform(-math.pi / 3, math.pi / 3)
        p0 = (d * math.cos(b), d * math.sin(b))
        a = rng.uniform(-math.pi, math.pi)
        direction = np.array([math.cos(a), math.sin(a)])
        if self.path == "straight":
            motion: Motion = LinearMotion(p0, tuple(self.target_speed * direction))
        else:
            p1 = np.asarray(p0) + rng.uniform(6.0, 12.0) * direction
            motion = PathMotion(np.array([p0, p1]), self.target_speed, "bounce")
        m = 40.0
        return Layout(
            np.zeros((0, 3)), (), (0.0, 0.0, 0.0), p0, (-m, -m, m, m), target_motion=motion
        )


@dataclass(frozen=True)
class DynamicScenario:
    """The ``random`` field plus moving obstacles; ``difficulty`` scales both.

    Movers follow constant velocities, waypoint patrols or bounded random walks,
    never starting within ``clearance`` of the start pose or the target.
    """

    difficulty: float = 0.5
    """Difficulty knob in [0, 1]."""
    max_movers: int = 6
    """Number of movers at difficulty 1 (at least 1 at difficulty 0)."""
    max_speed: float = 1.2
    """Largest mover speed [m/s]."""
    clearance: float = 4.0
    """Minimum initial distance of a mover from the start and the target [m]."""

    def sample(self, rng: np.random.Generator) -> Layout:
        """Draw the static field, then the movers."""
        base = RandomScenario(difficulty=self.difficulty).sample(rng)
        n = max(1, round(self.difficulty * self.max_movers))
        x0, y0, x1, y1 = base.bounds
        start = np.asarray(base.start[:2])
        target = np.asarray(base.target)
        movers: list[Mover] = []
        for _ in range(50 * n):
            if len(movers) >= n:
                break
            p = np.array([rng.uniform(x0 + 2, x1 - 2), rng.uniform(y0 + 2, y1 - 2)])
            if min(np.linalg.norm(p - start), np.linalg.norm(p - target)) < self.clearance:
                continue
            kind = rng.integers(3)
            speed = float(rng.uniform(0.3, 1.0) * self.max_speed)
            if kind == 0:
                a = rng.uniform(-math.pi, math.pi)
                w = p + rng.uniform(6.0, 15.0) * np.array([math.cos(a), math.sin(a)])
                motion: Motion = PathMotion(np.array([p, w]), speed, "bounce")
            elif kind == 1:
                pts = p + rng.uniform(-6.0, 6.0, (3, 2))
                motion = PathMotion(np.vstack([p, pts]), speed, "loop")
            else:
                motion = random_walk(rng, p, self.max_speed, (x0 + 1, y0 + 1, x1 - 1, y1 - 1))
            if rng.random() < 0.5:
                movers.append(Mover(motion, radius=float(rng.uniform(0.4, 0.8))))
            else:
                size = (float(rng.uniform(0.6, 1.4)), float(rng.uniform(0.6, 1.0)))
                movers.append(Mover(motion, size=size, angle=float(rng.uniform(0, math.pi))))
        return Layout(
            base.circles,
            base.polygons,
            base.start,
            base.target,
            base.bounds,
            base.walls,
            movers=tuple(movers),
        )


TrapKind = Literal["pocket", "wall-gap", "curtain", "corridor"]
TRAP_KINDS: tuple[str, ...] = ("pocket", "wall-gap", "curtain", "corridor")
"""The layouts of :class:`TrapScenario`, in the order ``kind="mixed"`` draws them."""

_Box = tuple[float, float, float, float]  # axis-aligned box (cx, cy, sx, sy) [m]


def _span_box(x0: float, x1: float, y0: float, y1: float) -> _Box:
    return (0.5 * (x0 + x1), 0.5 * (y0 + y1), abs(x1 - x0), abs(y1 - y0))


def _pocket(rng: np.random.Generator, d: float, distance: float):
    """A U-shaped pocket across the route, its opening towards the start."""
    t = 0.4
    width = rng.uniform(5.0, 7.0) + 2.0 * d
    depth = rng.uniform(3.0, 5.0) + 3.0 * d
    back = max(rng.uniform(0.5, 0.65) * distance, depth + 5.0)
    e = rng.uniform(-1.0, 1.0)
    half = 0.5 * width
    boxes = [
        _span_box(back, back + t, e - half - t, e + half + t),
        _span_box(back - depth, back, e + half, e + half + t),
        _span_box(back - depth, back, e - half - t, e - half),
    ]
    arena = (-8.0, -half - 10.0, distance + 8.0, half + 10.0)
    return boxes, [], (distance, 0.0), arena


def _gap_offset(rng: np.random.Generator, lo: float, hi: float) -> float:
    return (1.0 if rng.random() < 0.5 else -1.0) * rng.uniform(lo, hi)


def _wall_gap(rng: np.random.Generator, d: float, distance: float):
    """A wall across the whole arena with one gap away from the straight line."""
    t = 0.4
    x = rng.uniform(0.35, 0.65) * distance
    gap = rng.uniform(3.0, 3.5) - 0.5 * d
    o = _gap_offset(rng, 4.0, 6.0 + 6.0 * d)
    h = abs(o) + 0.5 * gap + rng.uniform(5.0, 8.0)
    boxes = [
        _span_box(x, x + t, -h - t, o - 0.5 * gap),
        _span_box(x, x + t, o + 0.5 * gap, h + t),
    ]
    return boxes, [], (distance, 0.0), (-8.0, -h, distance + 8.0, h)


def _curtain(rng: np.random.Generator, d: float, distance: float):
    """A row of discs across the whole arena, too close to pass but for one gap."""
    x = rng.uniform(0.35, 0.65) * distance
    r = rng.uniform(0.4, 0.8)
    narrow = rng.uniform(0.3, 0.6)
    gap = rng.uniform(3.0, 3.5) - 0.5 * d
    o = _gap_offset(rng, 2.0, 4.0 + 6.0 * d)
    h = abs(o) + 0.5 * gap + rng.uniform(5.0, 8.0)
    pitch = 2.0 * r + narrow
    discs = []
    for sign, edge in ((1.0, o + 0.5 * gap), (-1.0, o - 0.5 * gap)):
        y = edge + sign * r
        while sign * y - r < h:
            discs.append((x, y, r))
            y += sign * pitch
    return [], discs, (distance, 0.0), (-8.0, -h, distance + 8.0, h)


def _corridor(rng: np.random.Generator, d: float, distance: float):
    """A closed-ended corridor from the start that turns by 90° before it opens."""
    t = 0.4
    w = rng.uniform(3.5, 4.0) - 0.5 * d
    a = rng.uniform(6.0, 9.0)
    b = rng.uniform(5.0, 8.0)
    back, hw = -2.5, 0.5 * w
    exit_y = hw + b
    boxes = [
        _span_box(back - t, a + hw + t, -hw - t, -hw),  # far side of the first leg
        _span_box(back - t, back, -hw, hw + t),  # closed end behind the start
        _span_box(back, a - hw, hw, hw + t),  # inner side of the first leg
        _span_box(a + hw, a + hw + t, -hw, exit_y),  # outer side, both legs
        _span_box(a - hw - t, a - hw, hw + t, exit_y),  # inner side of the second leg
    ]
    target = (a + rng.uniform(-1.0, 3.0), exit_y + rng.uniform(3.0, 6.0))
    arena = (back - t - 5.0, -hw - t - 5.0, a + hw + 8.0, target[1] + 6.0)
    return boxes, [], target, arena


_TRAP_BUILDERS = {
    "pocket": _pocket,
    "wall-gap": _wall_gap,
    "curtain": _curtain,
    "corridor": _corridor,
}


@dataclass(frozen=True)
class TrapScenario:
    """Seeded layouts that trap a purely local planner; every one has a way through.

    Kinds (``kind``; ``mixed`` draws one per layout): ``pocket`` (a U-shaped pocket
    across the route, open towards the start), ``wall-gap`` (a wall across the whole
    arena with one gap away from the straight line), ``curtain`` (a row of discs across
    the arena, their gaps narrower than the car but for one) and ``corridor`` (the car
    starts in a closed-ended corridor that turns by 90° before it opens; the target lies
    beyond its exit). ``difficulty`` in [0, 1] deepens the pocket, narrows the gaps and
    the corridor and moves the gap farther off the straight line. Each layout is built
    with the route along +x, then mirrored and turned by a multiple of 90° (so walls
    stay parallel to the arena's boundary walls).

    Every layout is checked on its ground truth: a disc of ``solvable_radius`` must have
    a way from the start to the target (:func:`carnav_env.pathfinding.shortest_path`);
    otherwise the layout is drawn again.
    """

    kind: Literal["mixed", "pocket", "wall-gap", "curtain", "corridor"] = "mixed"
    """Which layout to draw; ``mixed`` draws among :data:`TRAP_KINDS` uniformly."""
    difficulty: float = 0.5
    """Difficulty knob in [0, 1]."""
    min_distance: float = 18.0
    """Smallest start–target distance along the route [m] (not for ``corridor``)."""
    max_distance: float = 28.0
    """Largest start–target distance along the route [m] (not for ``corridor``)."""
    max_heading_error: float = math.pi / 3
    """Largest |start heading − route direction| [rad] (a quarter of it in ``corridor``)."""
    solvable_radius: float = 0.75
    """Inflation radius of the solvability check [m]: half the car's width plus a margin
    for the planner's 0.5 m cells."""
    max_attempts: int = 50
    """Draws before giving up on a solvable layout."""

    def __post_init__(self) -> None:
        o = type(self).__name__
        check(
            self.kind in ("mixed", *TRAP_KINDS),
            o,
            "kind",
            self.kind,
            f"must be 'mixed' or one of {TRAP_KINDS}",
        )
        in_range(o, "difficulty", self.difficulty, 0.0, 1.0)
        positive(o, min_distance=self.min_distance, solvable_radius=self.solvable_radius)
        check(
            is_number(self.max_distance) and self.max_distance >= self.min_distance,
            o,
            "max_distance",
            self.max_distance,
            f"must be >= min_distance={self.min_distance}",
        )
        check(
            self.min_distance >= 12.0,
            o,
            "min_distance",
            self.min_distance,
            "must be >= 12 (room for the trap)",
        )
        in_range(o, "max_heading_error", self.max_heading_error, 0.0, math.pi)
        integer(o, "max_attempts", self.max_attempts, 1)

    def sample(self, rng: np.random.Generator) -> Layout:
        """Draw layouts until one is solvable (see the class docstring).

        Raises:
            RuntimeError: if ``max_attempts`` draws gave no solvable layout.
        """
        for _ in range(self.max_attempts):
            layout = self._draw(rng)
            if math.isfinite(shortest_path(layout, self.solvable_radius).length):
                return layout
        raise RuntimeError(f"{self!r}: no solvable layout in {self.max_attempts} draws")

    def _draw(self, rng: np.random.Generator) -> Layout:
        kind = self.kind if self.kind != "mixed" else TRAP_KINDS[int(rng.integers(len(TRAP_KINDS)))]
        distance = rng.uniform(self.min_distance, self.max_distance)
        boxes, discs, target, arena = _TRAP_BUILDERS[kind](rng, self.difficulty, distance)
        spread = self.max_heading_error * (0.25 if kind == "corridor" else 1.0)
        heading = rng.uniform(-spread, spread)
        mirror = 1.0 if rng.random() < 0.5 else -1.0
        turns = int(rng.integers(4))

        def place(x: float, y: float) -> tuple[float, float]:
            y = mirror * y
            for _ in range(turns):
                x, y = -y, x
            return x, y

        swap = turns % 2 == 1
        polygons = []
        for cx, cy, sx, sy in boxes:
            px, py = place(cx, cy)
            polygons.append(box_polygon(px, py, *((sy, sx) if swap else (sx, sy))))
        circles = np.array([(*place(x, y), r) for x, y, r in discs]).reshape(-1, 3)
        corners = np.array([place(arena[0], arena[1]), place(arena[2], arena[3])])
        lo, hi = corners.min(axis=0), corners.max(axis=0)
        start_heading = mirror * heading + turns * 0.5 * math.pi
        return Layout(
            circles=circles,
            polygons=tuple(polygons),
            start=(0.0, 0.0, float(math.remainder(start_heading, 2.0 * math.pi))),
            target=tuple(float(v) for v in place(*target)),
            bounds=(float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])),
            walls=True,
        )


SCENARIOS: dict[str, type] = {
    "paper": PaperScenario,
    "paper-detection": PaperDetectionScenario,
    "experiment-box": ExperimentBoxScenario,
    "random": RandomScenario,
    "empty": EmptyScenario,
    "crossing": CrossingScenario,
    "moving-target": MovingTargetScenario,
    "dynamic": DynamicScenario,
    "trap": TrapScenario,
}
"""Scenario classes by name."""


def make_scenario(name: str, **kwargs: object) -> Scenario:
    """Build a named scenario; keyword arguments go to its dataclass.

    Raises:
        ValueError: naming an unknown scenario or setting.
    """
    if name not in SCENARIOS:
        raise ValueError(f"unknown scenario {name!r}; known: {sorted(SCENARIOS)}")
    cls = SCENARIOS[name]
    try:
        return cls(**kwargs)
    except TypeError as exc:
        raise ValueError(f"bad setting for scenario {name!r}: {exc}") from None


__all__ = [
    "Layout",
    "Scenario",
    "SCENARIOS",
    "make_scenario",
    "box_polygon",
    "PaperScenario",
    "PaperDetectionScenario",
    "ExperimentBoxScenario",
    "EmptyScenario",
    "RandomScenario",
    "Mover",
    "CrossingScenario",
    "MovingTargetScenario",
    "DynamicScenario",
    "TrapScenario",
    "TRAP_KINDS",
]
