"""The pymunk world: static obstacles, the car's footprint and contact detection.

This is the only module that imports pymunk. The car is a kinematic body whose
pose the kinematic model sets at every physics step; a collision is any overlap
of its 1.2 m × 0.8 m rectangle with an obstacle shape, found by pymunk's
``shape_query``. Resets reuse the space: the car body stays, obstacle shapes
are swapped.
"""

from __future__ import annotations

import math

import numba
import numpy as np
import pymunk
from numpy.typing import NDArray

from carnav_env.config import VehicleParams
from carnav_env.geometry import point_segment_distance
from carnav_env.scenarios import Layout

CAR_CATEGORY = 0b10
OBSTACLE_CATEGORY = 0b01
_RAY_FILTER = pymunk.ShapeFilter(mask=pymunk.ShapeFilter.ALL_MASKS() ^ CAR_CATEGORY)


@numba.njit(cache=True, nogil=True)
def _clear_of_obstacles(x, y, reach, circles, edges, poly_start):  # noqa: D103
    # Conservative broad phase: True when no static obstacle comes within ``reach`` of
    # (x, y). circles (n, 3) discs; edges (m, 4) segments: first every polygon's edges
    # (polygon p owns edges[poly_start[p]:poly_start[p + 1]], counter-clockwise), then
    # the walls. A point inside a convex polygon is caught by its edge signs.
    for i in range(circles.shape[0]):
        dx = x - circles[i, 0]
        dy = y - circles[i, 1]
        if math.sqrt(dx * dx + dy * dy) - circles[i, 2] <= reach:
            return False
    for i in range(edges.shape[0]):
        ax = edges[i, 0]
        ay = edges[i, 1]
        if point_segment_distance(x, y, ax, ay, edges[i, 2] - ax, edges[i, 3] - ay) <= reach:
            return False
    for p in range(poly_start.shape[0] - 1):
        inside = True
        for i in range(poly_start[p], poly_start[p + 1]):
            ex = edges[i, 2] - edges[i, 0]
            ey = edges[i, 3] - edges[i, 1]
            if ex * (y - edges[i, 1]) - ey * (x - edges[i, 0]) < 0.0:
                inside = False
                break
        if inside:
            return False
    return True


class World:
    """A pymunk space holding the obstacles of one :class:`Layout` and the car footprint."""

    def __init__(self, vehicle: VehicleParams) -> None:
        """Create the space and the car's kinematic body (no obstacles yet)."""
        self.space = pymunk.Space()
        self.space.gravity = (0.0, 0.0)
        self._car_body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        self._car_shape = pymunk.Poly.create_box(self._car_body, (vehicle.length, vehicle.width))
        self._car_shape.filter = pymunk.ShapeFilter(categories=CAR_CATEGORY)
        self.space.add(self._car_body, self._car_shape)
        # Car pose not yet given to pymunk (set before the next query): a broad-phase
        # miss then costs no pymunk property writes.
        self._pending_pose: tuple[float, float, float] | None = None
        self._obstacles: list[pymunk.Shape] = []
        self._mover_bodies: list[pymunk.Body] = []
        self._bp_circles = np.zeros((0, 3))
        self._bp_edges = np.zeros((0, 4))
        self._bp_poly_start = np.zeros(1, dtype=np.int64)
        self._reach = math.hypot(0.5 * vehicle.length, 0.5 * vehicle.width)

    def set_layout(self, layout: Layout, walls: bool) -> None:
        """Replace the obstacle shapes with those of ``layout`` (walls on its bounds if asked)."""
        if self._obstacles:
            self.space.remove(*self._obstacles)
        static = self.space.static_body
        shapes: list[pymunk.Shape] = []
        for cx, cy, r in layout.circles:
            shapes.append(pymunk.Circle(static, float(r), offset=(float(cx), float(cy))))
        for poly in layout.polygons:
            shapes.append(pymunk.Poly(static, [tuple(map(float, v)) for v in poly], radius=0.0))
        if walls:
            for x0, y0, x1, y1 in layout.wall_segments():
                shapes.append(pymunk.Segment(static, (x0, y0), (x1, y1), 0.0))
        # The same static obstacles as arrays, for the compiled broad phase: the ray
        # caster's primitives (every polygon's edges in order, then the walls).
        geometry = layout.geometry(walls=walls)
        self._bp_circles = geometry.circles
        self._bp_edges = geometry.segments
        self._bp_poly_start = np.cumsum([0] + [len(p) for p in layout.polygons]).astype(np.int64)
        bodies: list[pymunk.Body] = []
        for m in layout.movers:
            body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
            if m.is_disc:
                shape = pymunk.Circle(body, float(m.radius))
            else:
                shape = pymunk.Poly.create_box(body, tuple(map(float, m.size)))
                body.angle = float(m.angle)
            bodies.append(body)
            shapes.append(shape)
        for s in shapes:
            s.filter = pymunk.ShapeFilter(categories=OBSTACLE_CATEGORY)
        self.space.add(*bodies, *shapes)
        self._obstacles = [*bodies, *shapes]
        self._mover_bodies = bodies
        if bodies:
            self.set_movers(layout.mover_centres(0.0))

    def set_movers(self, centres: NDArray[np.float64]) -> None:
        """Place the moving obstacles' centres, ``(n_movers, 2)`` [m]."""
        for body, c in zip(self._mover_bodies, centres, strict=True):
            body.position = (float(c[0]), float(c[1]))
            self.space.reindex_shapes_for_body(body)

    @property
    def car_body(self) -> pymunk.Body:
        """The car's kinematic body, at the car's latest pose."""
        self._sync_car()
        return self._car_body

    @property
    def car_shape(self) -> pymunk.Poly:
        """The car's footprint shape (1.2 m × 0.8 m by default), at the car's latest pose."""
        self._sync_car()
        return self._car_shape

    def set_car_pose(self, x: float, y: float, heading: float) -> None:
        """Move the car's body (its centre) to (x, y) with heading [rad]."""
        self._pending_pose = None
        self._car_body.position = (x, y)
        self._car_body.angle = heading

    def _sync_car(self) -> None:
        if self._pending_pose is not None:
            self.set_car_pose(*self._pending_pose)

    def in_collision(self) -> bool:
        """Whether the car footprint at its current pose overlaps any obstacle."""
        self._sync_car()
        return bool(self.space.shape_query(self._car_shape))

    def first_collision(
        self,
        centre_poses: NDArray[np.float64],
        mover_centres: NDArray[np.float64] | None = None,
        sweep: float | None = None,
    ) -> int:
        """Index of the first of ``(K, 3)`` car-centre poses in collision, or −1.

        ``mover_centres`` ``(K, n_movers, 2)`` places the moving obstacles at each of
        the K instants. ``sweep`` is an upper bound on how far the centre moves from
        its first pose (e.g. |u1|·T); it is computed when not given. The car (and
        movers) are left at the colliding instant, or at the last one if none collides.
        """
        body = self._car_body
        query = self.space.shape_query
        shape = self._car_shape
        movers = mover_centres is not None and len(self._mover_bodies) > 0
        if not movers:
            # Broad phase: nothing within the footprint's reach of the swept poses.
            x0, y0 = centre_poses[0, 0], centre_poses[0, 1]
            if sweep is None:
                d = centre_poses[:, :2] - centre_poses[0, :2]
                sweep = float(np.sqrt(np.max(np.einsum("ij,ij->i", d, d))))
            reach = self._reach + sweep + 1e-6
            if self._mover_bodies:  # movers held where they are: pymunk knows them
                clear = self.space.point_query_nearest((x0, y0), reach, _RAY_FILTER) is None
            else:
                clear = _clear_of_obstacles(
                    float(x0),
                    float(y0),
                    reach,
                    self._bp_circles,
                    self._bp_edges,
                    self._bp_poly_start,
                )
            if clear:
                x, y, th = centre_poses[-1].tolist()
                self._pending_pose = (x, y, th)
                return -1
        self._pending_pose = None
        for k in range(centre_poses.shape[0]):
            if movers:
                self.set_movers(mover_centres[k])
            body.position = (centre_poses[k, 0], centre_poses[k, 1])
            body.angle = centre_poses[k, 2]
            if query(shape):
                return k
        return -1

    def distance_to_obstacles(
        self, point: tuple[float, float], max_distance: float = 100.0
    ) -> float:
        """Distance from a point to the nearest obstacle surface (negative inside), capped."""
        hit = self.space.point_query_nearest(point, max_distance, _RAY_FILTER)
        return max_distance if hit is None else float(hit.distance)

    def segment_query_first(
        self, start: tuple[float, float], end: tuple[float, float]
    ) -> float | None:
        """Distance from ``start`` to the first obstacle along the segment, or None.

        pymunk's own ray cast, the oracle the compiled lidar is tested against.
        """
        hit = self.space.segment_query_first(start, end, 0.0, _RAY_FILTER)
        if hit is None:
            return None
        return hit.alpha * math.dist(start, end)
