"""The ``trap`` scenario family (docs/ALGORITHMS.md §5.4): layouts that trap a purely local planner.

Every layout has a way through, checked on its ground truth with
:func:`carnav_env.pathfinding.shortest_path` when it is drawn (docs/ALGORITHMS.md §6.1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from carnav_env.layout import Layout, box_polygon
from carnav_env.layout_routes import shortest_path
from carnav_env.validate import check, in_range, integer, is_number, positive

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


__all__ = ["TRAP_KINDS", "TrapKind", "TrapScenario"]
