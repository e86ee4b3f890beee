"""Named, seeded scenarios (docs/ALGORITHMS.md §5) that produce obstacle layouts.

World frame: x east, y north, heading counter-clockwise from +x; metres, radians.
Every scenario is a frozen dataclass with ``sample(rng) -> Layout``; all random
draws come from the generator passed in (the env's ``np_random``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from carnav_env.layout import Layout, Mover, Scenario, box_polygon
from carnav_env.missions import Clutter, Mission, MissionGenerator, load_mission
from carnav_env.motion import LinearMotion, Motion, PathMotion, random_walk
from carnav_env.trap_scenarios import TRAP_KINDS, TrapScenario
from carnav_env.validate import (
    at_least,
    check,
    in_range,
    integer,
    non_negative,
    positive,
)


@dataclass(frozen=True)
class PaperScenario:
    """Target seeking with two static discs (paper Fig. 8, docs/ALGORITHMS.md §5.1)."""

    obstacle_radius: float = 1.0
    """Radius of both discs [m] (not stated in the paper; 0.5–3 m all work)."""

    def __post_init__(self) -> None:
        positive(type(self).__name__, obstacle_radius=self.obstacle_radius)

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
    """Obstacle-detection run of paper Figs. 6–7 (docs/ALGORITHMS.md §5.2, its suggested layout).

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
        o = type(self).__name__
        positive(o, min_distance=self.min_distance)
        at_least(o, "max_distance", self.max_distance, "min_distance", self.min_distance)
        in_range(o, "max_bearing", self.max_bearing, 0.0, math.pi)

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
        o = type(self).__name__
        in_range(o, "difficulty", self.difficulty, 0.0, 1.0)
        integer(o, "min_obstacles", self.min_obstacles, 0)
        integer(o, "max_obstacles", self.max_obstacles, self.min_obstacles)
        positive(o, min_distance=self.min_distance)
        at_least(o, "max_distance", self.max_distance, "min_distance", self.min_distance)
        in_range(o, "box_fraction", self.box_fraction, 0.0, 1.0)
        non_negative(o, clearance=self.clearance)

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


def mission_bounds(mission: Mission, margin: float = 5.0) -> tuple[float, float, float, float]:
    """Bounding box of a mission's route and fence plus ``margin`` [m] (the arena, the grid)."""
    pts: list[Any] = [mission.path_xy]
    if mission.fence_vertices_xy is not None:
        pts.append(mission.fence_vertices_xy)
    allp = np.vstack(pts)
    lo, hi = allp.min(axis=0) - margin, allp.max(axis=0) + margin
    return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])


@dataclass(frozen=True)
class MissionScenario:
    """A GPS waypoint mission (docs/ALGORITHMS.md §5.5) with clutter along its legs.

    The car starts at the mission's start, heading along the first leg; the goal is the
    active waypoint, which moves on when the car comes within its acceptance radius.
    The mission is ``mission`` (a :class:`~carnav_env.missions.Mission` or the path of a
    ``.gpx``, ``.plan`` or ``.toml`` file, loaded once) or, when that is ``None``, a new
    one from ``generator`` at every reset. ``clutter`` (``None``: none) places discs and
    boxes along the legs from the env's generator, never closing a leg off.

    The episode's time limit is the mission's length over ``time_limit_speed`` plus
    ``time_limit_slack``; the arena is the bounding box of the route and the fence.
    """

    mission: Mission | str | Path | None = None
    """The mission, a mission file, or ``None`` for a generated one per episode."""
    generator: MissionGenerator = field(default_factory=MissionGenerator)
    """Random missions (when ``mission`` is ``None``); a dict gives its fields."""
    clutter: Clutter | None = field(default_factory=Clutter)
    """Obstacles along the legs, or ``None``; a dict gives its fields."""
    fence_margin: float = 0.0
    """A breach is an estimated car centre less than this far inside the fence [m]."""
    time_limit_speed: float = 0.5
    """Mean speed the time limit allows for [m/s]."""
    time_limit_slack: float = 60.0
    """Time added to the limit [s]."""
    arena_margin: float = 5.0
    """Room round the route and the fence in the arena bounds [m]."""

    def __post_init__(self) -> None:
        o = type(self).__name__
        mission = self.mission
        if isinstance(mission, (str, Path)):
            mission = load_mission(mission)  # MissionError names the file and the item
        check(
            mission is None or isinstance(mission, Mission),
            o,
            "mission",
            mission,
            "must be a Mission, a mission file path or None",
        )
        object.__setattr__(self, "mission", mission)
        for name, cls in (("generator", MissionGenerator), ("clutter", Clutter)):
            value = getattr(self, name)
            if isinstance(value, dict):
                try:
                    value = cls(**value)
                except TypeError as exc:
                    raise ValueError(f"{o}.{name}={value!r} is invalid: {exc}") from None
                object.__setattr__(self, name, value)
            ok = isinstance(value, cls) or (name == "clutter" and value is None)
            check(ok, o, name, value, f"must be a {cls.__name__} or a dict of its fields")
        non_negative(o, fence_margin=self.fence_margin, time_limit_slack=self.time_limit_slack)
        positive(o, time_limit_speed=self.time_limit_speed, arena_margin=self.arena_margin)

    def sample(self, rng: np.random.Generator) -> Layout:
        """The mission (drawn from ``rng`` if generated) and its clutter."""
        mission: Mission = self.mission if self.mission is not None else self.generator.sample(rng)  # type: ignore[assignment]
        circles, polys = np.zeros((0, 3)), ()
        if self.clutter is not None:
            circles, boxes = self.clutter.place(rng, mission.path_xy, mission.fence)
            polys = tuple(box_polygon(*b) for b in boxes.tolist())
        sx, sy = mission.start_xy.tolist()
        tx, ty = mission.waypoints_xy[0].tolist()
        return Layout(
            circles=circles,
            polygons=polys,
            start=(sx, sy, mission.initial_course),
            target=(tx, ty),
            bounds=mission_bounds(mission, self.arena_margin),
            mission=mission,
            time_limit=mission.length / self.time_limit_speed + self.time_limit_slack,
            fence_margin=self.fence_margin,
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
    "mission": MissionScenario,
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
    "MissionScenario",
    "mission_bounds",
    "TrapScenario",
    "TRAP_KINDS",
]
