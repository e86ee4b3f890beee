"""``potential-field-global``: a route on the sensor-built map, followed by the paper's field.

The classical navigation stack (docs/ALGORITHMS.md §6.7): a global layer
(:mod:`controllers.planning`) plans a route on the observation's ``map`` window and a
local layer, the reference controller (:class:`controllers.reference.PotentialFieldPolicy`:
Ge & Cui forces, Bemporad's law), tracks it by attraction to a look-ahead point on the
route while its repulsive terms keep reacting to the crop and the tracked obstacles of
the same observation. Moving tracks are drawn into the route's map where they will be when
the car can get there (:func:`controllers.movers.mark_conflicts`), so the route passes
behind a crossing mover; the local layer's velocity terms react to them too. When the
look-ahead point lies behind the car, the local layer's forward/backward decision (Eqn 17)
reverses towards it.

**Observation.** Besides ``grid``, ``state``, ``scan`` and ``obstacles`` the policy reads
the two keys of the env's map option (``CarNavConfig(map=MapObservationConfig())``, set by
:func:`controllers.registry.policy_env_config`; the hardware adapter builds the same
observation), and raises an error naming that option when they are missing: ``map``, a
world-aligned uint8 window of the global grid (0 where never seen *or* seen free), and
``map_pose``, the estimated pose (x, y, θ) in it (:mod:`carnav_env.observation`).

The goal comes from ``state`` (body frame). Successive windows differ by whole cells; the
policy follows the shift from the jump of ``map_pose`` (the car moves far less than half
a cell per decision), so a route stays valid across windows.

**Replanning.** A route is replanned when there is none yet, every ``replan_period``
seconds (new cells seen), at once when an obstacle cell appears too close to the route
ahead (:meth:`controllers.planning.RoutePlanner.first_contact`), when the car is more than
``max_deviation`` from the route, when the goal has moved by ``goal_moved`` since the plan,
and when a route that ends on the window's border has less than ``lookahead`` plus 2 m
left. Between replans a decision costs a projection onto the route and one local step.

**No route** (the known map encloses the target or the car, or the target lies in an
obstacle cell): the car brakes to a stop at ``a_max`` with the steering held, reports it in
``last_diagnostics`` and replans every ``replan_period``, since the map may open up.

**State** (SB3's ``state``): float64 ``(n, width)``: the local layer's memory
(:data:`controllers.reference.MEMORY_FIELDS`), :data:`ROUTE_FIELDS` (the start pose among
them, for the planner's blind sector), then the route's vertices (x0, y0, x1, y1, …), all
in the current map window's frame.

**Diagnostics.** The local layer's dict (:mod:`controllers.base`) plus ``route`` (``(k, 2)``
body-frame vertices, empty without a route), ``lookahead`` (body-frame point or ``None``),
``route_status`` (``ok``, ``no-route``, ``goal-blocked``), ``replanned`` (the reason, or
``None``) and ``route_cost`` [m].
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from carnav_env.config import CarNavConfig
from carnav_env.observation import (
    OBSTACLE_FIELDS,
    OBSTACLE_SLOTS,
    STATE_FIELDS,
    STATE_INDEX,
)
from controllers.base import Observation, batch_size, episode_starts
from controllers.global_config import GlobalPolicyConfig
from controllers.local_planner import brake
from controllers.movers import mark_conflicts, mark_swept, moving_discs, trail_discs
from controllers.planning import NO_ROUTE, ROUTE_OK, STATUS_NAMES, RoutePlanner
from controllers.reference import MEMORY_FIELDS, PotentialFieldPolicy, fresh_memory
from controllers.route_geometry import point_at, project, tail_from, within_bearing
from controllers.steering import to_action

ROUTE_FIELDS: tuple[str, ...] = (
    "plan_age",  # time since the last plan [s] (inf: plan at the next decision)
    "last_map_x",  # map_pose x at the last decision [m] (nan: none)
    "last_map_y",  # map_pose y at the last decision [m]
    "route_status",  # ROUTE_OK, NO_ROUTE, GOAL_BLOCKED, or −1 before the first plan
    "route_points",  # number of route vertices stored
    "reaches_goal",  # 1 if the route ends at the goal, 0 if on the window's border
    "plan_goal_x",  # goal at the last plan, in the current window's frame [m]
    "plan_goal_y",
    "route_cost",  # cost-to-go at the plan [m]
    "progress",  # arc length of the car's projection onto the route [m]
    "reversing",  # 1 while the route is followed in reverse
    "stall_time",  # time the car has stood still with a route [s]
    "mode_hold",  # time left during which the driving direction is held [s]
    "mean_speed",  # |speed| low-passed over stall_filter [m/s]
    "start_x",  # the first decision's pose, in the current window's frame [m] (nan: none)
    "start_y",
    "start_heading",  # [rad]
)
"""Names of the route columns of the policy's state, after the local memory."""

_L = len(MEMORY_FIELDS)
_R = {name: _L + i for i, name in enumerate(ROUTE_FIELDS)}
_PTS = _L + len(ROUTE_FIELDS)


@numba.njit(cache=True)
def _scan_occupancy(img, threshold, x0, y0, c, s, points, cell):  # type: ignore[no-untyped-def]
    """Cells ``img ≥ threshold``, and those of the body-frame points seen from (x0, y0, θ)."""
    ny, nx = img.shape
    occ = np.empty((ny, nx), dtype=np.bool_)
    for r in range(ny):
        for k in range(nx):
            occ[r, k] = img[r, k] >= threshold
    for i in range(points.shape[0]):
        px, py = points[i, 0], points[i, 1]
        col = int(math.floor((x0 + c * px - s * py) / cell))
        row = int(math.floor((y0 + s * px + c * py) / cell))
        if 0 <= row < ny and 0 <= col < nx:
            occ[row, col] = True
    return occ


@numba.njit(cache=True)
def _nearest_square(img, threshold, coords, behind, points):  # type: ignore[no-untyped-def]
    """Least squared distance [m²] to the crop's obstacle cells behind body x ``behind``."""
    best = np.inf
    n = img.shape[0]
    for r in range(n):
        for k in range(n):
            if img[r, k] >= threshold and coords[k] < behind:
                best = min(best, coords[k] * coords[k] + coords[r] * coords[r])
    for i in range(points.shape[0]):  # and to the points (inf: none of either)
        best = min(best, points[i, 0] * points[i, 0] + points[i, 1] * points[i, 1])
    return best


class GlobalPotentialFieldPolicy:
    """``potential-field-global`` behind SB3's ``predict`` (see the module docstring).

    Attributes:
        env_config: The env's configuration.
        config: The policy's settings.
        local: The local layer (a reference policy with ``config.local``), used while
            the route is followed in reverse.
        local_forward: The same with ``allow_reverse`` off, used otherwise.
        planner: The global layer.
        last_diagnostics: The side channel of :mod:`controllers.base`.
    """

    def __init__(
        self, env_config: CarNavConfig | None = None, config: GlobalPolicyConfig | None = None
    ) -> None:
        """Build the policy.

        Args:
            env_config: The env's ``CarNavConfig`` (``CarNavConfig()`` if omitted).
            config: The policy's settings (``GlobalPolicyConfig()`` if omitted).
        """
        self.env_config = CarNavConfig() if env_config is None else env_config
        self.config = GlobalPolicyConfig() if config is None else config
        if not isinstance(self.env_config, CarNavConfig):
            raise ValueError(f"env_config must be a CarNavConfig, got {self.env_config!r}")
        if not isinstance(self.config, GlobalPolicyConfig):
            raise ValueError(f"config must be a GlobalPolicyConfig, got {self.config!r}")
        grid = self.env_config.grid
        self.local = PotentialFieldPolicy(self.env_config, self.config.local)
        self.local_forward = PotentialFieldPolicy(
            self.env_config, replace(self.config.local, allow_reverse=False)
        )
        self.planner = RoutePlanner(
            self.config.planner,
            self.env_config.vehicle,
            grid.cell,
            int(round(255 * grid.threshold)),
        )
        self.width = _PTS + 2 * self.config.planner.max_vertices
        half = 0.5 * self.env_config.vehicle.wheelbase
        self._axle_points = {"front": (half, 0.0), "rear": (-half, 0.0)}
        self.last_diagnostics: dict[str, Any] | None = None

    def fresh_memory(self, n: int) -> NDArray[np.float64]:
        """``(n, width)`` state rows for new episodes."""
        mem = np.zeros((n, self.width))
        mem[:, :_L] = fresh_memory(n)
        mem[:, _R["plan_age"]] = np.inf
        mem[:, _R["last_map_x"]] = np.nan
        mem[:, _R["last_map_y"]] = np.nan
        mem[:, _R["route_status"]] = -1.0
        mem[:, _R["mean_speed"]] = 1.0  # no stall before the car had time to start
        mem[:, _R["start_x"] : _R["start_heading"] + 1] = np.nan
        return mem

    # ----------------------------------------------------------------- one decision
    def _window_with_scan(self, window: NDArray, pose: NDArray, points: NDArray) -> NDArray:
        """The map window with the cells of the scan's returns set to 255."""
        cell = self.planner.cell
        window = np.array(window, dtype=np.uint8).reshape((1,) + np.shape(window)[-2:])
        ny, nx = window.shape[-2:]
        c, s = math.cos(pose[2]), math.sin(pose[2])
        col = np.floor((pose[0] + c * points[:, 0] - s * points[:, 1]) / cell).astype(np.int64)
        row = np.floor((pose[1] + s * points[:, 0] + c * points[:, 1]) / cell).astype(np.int64)
        ok = (row >= 0) & (row < ny) & (col >= 0) & (col < nx)
        window[0, row[ok], col[ok]] = 255
        return window

    def _occupied_with_scan(self, window: NDArray, pose: NDArray, points: NDArray) -> NDArray:
        """The obstacle cells of the map window, those of the scan's returns included."""
        img = np.ascontiguousarray(np.reshape(window, np.shape(window)[-2:]), dtype=np.uint8)
        return _scan_occupancy(
            img,
            self.planner.threshold,
            float(pose[0]),
            float(pose[1]),
            math.cos(pose[2]),
            math.sin(pose[2]),
            np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2),
            self.planner.cell,
        )

    def _yield_speed(
        self,
        movers: NDArray[np.float64],
        pts: NDArray[np.float64],
        s_car: float,
        shape: tuple[int, ...],
    ) -> float:
        """The speed from which braking stops ``yield_margin`` before a mover's path (or inf)."""
        cfg = self.config
        if cfg.yield_time <= 0 or len(movers) == 0:
            return math.inf
        swept = np.zeros(shape, dtype=bool)
        mark_swept(swept, movers, cfg.yield_time, self.planner.cell)
        tail = tail_from(pts, s_car)
        s = self.planner.first_contact(swept, tail, skip=0.0, radius=self.planner.lethal_radius)
        if s < cfg.yield_margin:  # no contact (−1), or the car is already in the way
            return math.inf
        return math.sqrt(2.0 * cfg.local.a_max * (s - cfg.yield_margin))

    def _replan_reason(
        self, mem: NDArray[np.float64], occupied: NDArray[np.bool_], pose: NDArray, goal
    ) -> str | None:
        cfg = self.config
        n = int(mem[_R["route_points"]])
        status = int(mem[_R["route_status"]])
        age = mem[_R["plan_age"]]
        if status < 0:
            return "first"
        if age >= cfg.replan_period - 1e-9:
            return "no-route" if n == 0 else "period"
        if n == 0:
            return None
        if math.hypot(goal[0] - mem[_R["plan_goal_x"]], goal[1] - mem[_R["plan_goal_y"]]) > (
            cfg.goal_moved
        ):
            return "goal-moved"
        pts = mem[_PTS : _PTS + 2 * n].reshape(n, 2)
        progress = mem[_R["progress"]]
        s, dev = project(pts, (pose[0], pose[1]), progress - 1.0, progress + 3.0)
        mem[_R["progress"]] = s
        if dev > cfg.max_deviation:
            return "deviation"
        tail = tail_from(pts, s)
        if not mem[_R["reaches_goal"]]:
            left = float(np.sum(np.hypot(*np.diff(tail, axis=0).T))) if len(tail) > 1 else 0.0
            if left < cfg.lookahead + 2.0:
                return "horizon"
        if self.planner.first_contact(occupied, tail, skip=1.0) >= 0.0:
            return "blocked"
        return None

    def _regulated_speed(
        self, crop: NDArray, points: NDArray[np.float64], lookahead: tuple[float, float]
    ) -> float:
        """The speed limit by the nearest obstacle and by the arc to the look-ahead point.

        The nearest obstacle: the scan's returns, and behind the scanner the crop's cells.
        """
        cfg, veh = self.config, self.env_config.vehicle
        img = np.ascontiguousarray(np.reshape(crop, np.shape(crop)[-2:]))
        d2 = _nearest_square(
            img,
            self.planner.threshold,
            self.local.crop_obstacles.coords,
            float(self.env_config.lidar.mount_x),
            np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2),
        )
        limit = veh.max_speed
        if math.isfinite(d2):
            d = math.sqrt(d2)
            frac = (d - cfg.stop_distance) / (cfg.slow_distance - cfg.stop_distance)
            limit *= min(max(frac, 0.0), 1.0)
        x, y = lookahead
        if abs(y) > 1e-9:
            radius = (x * x + y * y) / (2.0 * abs(y))  # pure pursuit's arc through the point
            limit *= min(radius / cfg.turn_radius, 1.0)
        return max(limit, cfg.min_speed)

    def _choose_direction(self, mem: NDArray[np.float64], ahead: float, speed: float) -> None:
        """Forwards or in reverse: by the look-ahead point, unless a stall flipped it."""
        cfg, dt = self.config, self.env_config.dt
        mem[_R["mode_hold"]] = max(mem[_R["mode_hold"]] - dt, 0.0)
        if mem[_R["mode_hold"]] == 0.0:
            if ahead < cfg.reverse_below:
                mem[_R["reversing"]] = 1.0
            elif ahead > 0.0:
                mem[_R["reversing"]] = 0.0
        k = min(dt / cfg.stall_filter, 1.0)
        mem[_R["mean_speed"]] += k * (abs(speed) - mem[_R["mean_speed"]])
        slow = mem[_R["mean_speed"]] < cfg.stall_speed
        mem[_R["stall_time"]] = mem[_R["stall_time"]] + dt if slow else 0.0
        if mem[_R["stall_time"]] >= cfg.stall_time - 0.5 * dt:
            mem[_R["reversing"]] = 1.0 - mem[_R["reversing"]]
            mem[_R["mode_hold"]] = cfg.hold_time
            mem[_R["stall_time"]] = 0.0

    def _lookahead_point(
        self,
        pts: NDArray[np.float64],
        s_car: float,
        occupied: NDArray[np.bool_],
        pose: NDArray,
    ) -> tuple[float, float]:
        """The farthest of the look-ahead candidates that the car sees in a straight line.

        Candidates lie ``lookahead`` × 1, ¾, ½, ⅜ along the route from the car's
        projection; the straight line from the car to the point must keep
        ``sight_clearance`` from every obstacle cell's centre (its first half metre, where
        the car is, unchecked), so the car does not cut a corner of the route into an
        obstacle. The nearest candidate is the fallback.
        """
        cfg = self.config
        car = (float(pose[0]), float(pose[1]))
        target = car
        for frac in (1.0, 0.75, 0.5, 0.375):
            target = point_at(pts, s_car + frac * cfg.lookahead)
            line = np.array([car, target])
            if self.planner.first_contact(occupied, line, 0.5, cfg.sight_clearance) < 0.0:
                break
        return target

    def decide(
        self,
        crop: NDArray,
        window: NDArray,
        map_pose: NDArray,
        state: NDArray,
        memory: NDArray[np.float64],
        obstacles: NDArray | None = None,
        scan: NDArray | None = None,
    ) -> tuple[NDArray[np.float32], NDArray[np.float64], dict[str, Any]]:
        """One decision for one observation.

        Args:
            crop: The observation's ``grid`` ``(1, S, S)``.
            window: The observation's ``map`` ``(1, M, M)``.
            map_pose: The observation's ``map_pose`` ``(3,)``.
            state: The observation's ``state`` vector.
            memory: This episode's state row.
            obstacles: The observation's ``obstacles`` (flat), or ``None``.
            scan: The observation's ``scan`` ranges, or ``None`` (with ``use_scan``).

        Returns:
            ``(action (2,) float32, new state row, diagnostics)``.
        """
        cfg, dt, cell = self.config, self.env_config.dt, self.planner.cell
        mem = np.array(memory, dtype=np.float64)
        pose = np.asarray(map_pose, dtype=np.float64)
        c, s = math.cos(pose[2]), math.sin(pose[2])
        gbx, gby = float(state[STATE_INDEX["goal_x"]]), float(state[STATE_INDEX["goal_y"]])
        goal = (pose[0] + c * gbx - s * gby, pose[1] + s * gbx + c * gby)

        # Follow the window's shift since the last decision (whole cells).
        n = int(mem[_R["route_points"]])
        if math.isfinite(mem[_R["last_map_x"]]):
            kx = round((mem[_R["last_map_x"]] - pose[0]) / cell)
            ky = round((mem[_R["last_map_y"]] - pose[1]) / cell)
            if kx or ky:
                shift = np.array([kx * cell, ky * cell])
                pts = mem[_PTS : _PTS + 2 * n].reshape(n, 2)
                pts -= shift
                mem[_R["plan_goal_x"]] -= shift[0]
                mem[_R["plan_goal_y"]] -= shift[1]
                mem[_R["start_x"] : _R["start_y"] + 1] -= shift
        else:  # the first decision: the start pose (the laser never looked behind it)
            mem[_R["start_x"] : _R["start_heading"] + 1] = pose
        mem[_R["last_map_x"]], mem[_R["last_map_y"]] = pose[0], pose[1]
        mem[_R["plan_age"]] += dt
        points = np.zeros((0, 2)) if scan is None else self.local.scan_points(scan)
        movers = moving_discs(obstacles, pose, cfg.local.moving_speed)
        # The map without the movers' trails; then what the laser sees now, without the
        # movers themselves (a trail of a false track cannot erase a wall the laser sees).
        if cfg.trail_time <= 0.0:  # the same, in one pass
            if cfg.use_scan:  # (the window with the scan's cells set to 255, thresholded)
                occupied = self._occupied_with_scan(window, pose, points)
            else:
                occupied = self.planner.occupied(window)
            self.planner.clear_discs(occupied, movers[:, :3])
        else:
            occupied = self.planner.occupied(window, trail_discs(movers, cfg.trail_time))
            if cfg.use_scan:
                seen = self._window_with_scan(np.zeros_like(window), pose, points)
                occupied |= self.planner.occupied(seen, movers[:, :3])
                window = self._window_with_scan(window, pose, points)
        if cfg.predict_time > 0.0:
            mark_conflicts(
                occupied,
                movers,
                (pose[0], pose[1]),
                self.env_config.vehicle.max_speed,
                cfg.arrival_margin,
                cfg.predict_time,
                cfg.predict_horizon,
                cell,
            )
        reason = self._replan_reason(mem, occupied, pose, goal)
        if reason is not None:
            start = tuple(mem[_R["start_x"] : _R["start_heading"] + 1])
            route = self.planner.plan(window, tuple(pose[:2]), goal, (), pose[2], occupied, start)
            k = len(route.points)
            mem[_PTS:] = 0.0
            mem[_PTS : _PTS + 2 * k] = route.points.reshape(-1)
            mem[_R["route_points"]] = k
            mem[_R["route_status"]] = route.status
            mem[_R["reaches_goal"]] = float(route.reaches_goal)
            mem[_R["plan_goal_x"]], mem[_R["plan_goal_y"]] = goal
            mem[_R["route_cost"]] = route.cost
            mem[_R["progress"]] = 0.0
            mem[_R["plan_age"]] = 0.0
        n = int(mem[_R["route_points"]])
        status = int(mem[_R["route_status"]])
        pts = mem[_PTS : _PTS + 2 * n].reshape(n, 2).copy()

        if status != ROUTE_OK or n == 0:
            veh = self.env_config.vehicle
            u1 = brake(float(state[STATE_INDEX["speed"]]), cfg.local.a_max, dt)
            action = to_action(u1, 0.0, veh.max_speed, veh.max_steer_rate)
            zero = (0.0, 0.0)
            diagnostics: dict[str, Any] = {
                "frame": "body",
                "points": dict(self._axle_points),
                "forces": {
                    "attractive": zero,
                    "repulsive_front": zero,
                    "repulsive_rear": zero,
                    "total": zero,
                },
                "emergency": False,
                "u1": float(u1),
                "u2": 0.0,
            }
            lookahead = None
        else:
            s_car = mem[_R["progress"]] if reason is None else 0.0
            target = self._lookahead_point(pts, s_car, occupied, pose)
            dx, dy = target[0] - pose[0], target[1] - pose[1]
            lookahead = (c * dx + s * dy, -s * dx + c * dy)
            if mem[_R["reaches_goal"]] and math.dist(target, pts[-1]) < 1e-9:
                lookahead = (gbx, gby)  # the route's end: the goal where it is now
            self._choose_direction(mem, lookahead[0], float(state[STATE_INDEX["speed"]]))
            reversing = bool(mem[_R["reversing"]])
            local = self.local if reversing else self.local_forward
            attract = lookahead
            if mem[_R["mode_hold"]] > 0.0 and (lookahead[0] > 0.0) == reversing:
                # Leave in the flipped direction, mirrored across the car's lateral axis:
                # Bemporad's law moves the front point towards the attractor, so in the
                # flipped direction the heading keeps turning towards the route (a
                # three-point turn).
                attract = (-lookahead[0], lookahead[1])
            attract = within_bearing(attract, cfg.max_bearing, reversing)
            limit = self._regulated_speed(crop, points, lookahead)
            s_now = mem[_R["progress"]] if reason is None else 0.0
            limit = min(limit, self._yield_speed(movers, pts, s_now, occupied.shape))
            action, mem[:_L], diagnostics = local.decide(
                crop, state, mem[:_L], obstacles, attract, limit, scan
            )
            diagnostics["speed_limit"] = limit
        rel = pts - pose[:2]
        diagnostics.update(
            {
                "route": np.column_stack(
                    (c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1])
                ),
                "lookahead": lookahead,
                "route_status": STATUS_NAMES.get(status, "none"),
                "no_route": status == NO_ROUTE or (status != ROUTE_OK and status >= 0),
                "replanned": reason,
                "route_cost": float(mem[_R["route_cost"]]),
            }
        )
        return action, mem, diagnostics

    # ---------------------------------------------------------------------- predict
    def predict(
        self,
        observation: Observation,
        state: NDArray[np.float64] | None = None,
        episode_start: NDArray[np.bool_] | bool | None = None,
        deterministic: bool = False,
    ) -> tuple[NDArray[np.float32], NDArray[np.float64]]:
        """SB3's ``predict`` for a single or batched observation.

        Args:
            observation: A ``CarNav-v0`` observation dict with ``map`` and ``map_pose``
                (see the module docstring), optionally batched.
            state: The state returned by the previous call, or ``None``.
            episode_start: ``(n,)`` bools; true rows of ``state`` are reset first.
            deterministic: Ignored (the policy has no randomness).

        Returns:
            ``(action, state)``: float32 ``(2,)`` or ``(n, 2)`` in [−1, 1], and the state.

        Raises:
            ValueError: on a malformed observation or state.
        """
        n = batch_size(observation)
        single = n is None
        n = 1 if single else n
        missing = [k for k in ("grid", "state", "map", "map_pose") if k not in observation]
        if missing:
            raise ValueError(
                f"observation lacks {missing}: potential-field-global reads the map window; "
                "build the env with CarNavConfig(map=MapObservationConfig()) "
                "(controllers.registry.policy_env_config does); "
                f"keys: {sorted(observation)}"
            )
        grids = np.asarray(observation["grid"])
        maps = np.asarray(observation["map"])
        poses = np.asarray(observation["map_pose"], dtype=np.float64).reshape(n, -1)
        states = np.asarray(observation["state"], dtype=np.float64).reshape(n, -1)
        if single:
            grids, maps = grids[None], maps[None]
        size = self.env_config.grid.crop_size
        if grids.shape != (n, 1, size, size):
            raise ValueError(
                f"observation['grid'] has shape {np.shape(observation['grid'])}; expected "
                f"(1, {size}, {size}) or (n, 1, {size}, {size}) with n={n}"
            )
        if maps.ndim != 4 or maps.shape[:2] != (n, 1) or maps.dtype != np.uint8:
            raise ValueError(
                f"observation['map'] must be uint8 (1, M, M) or (n, 1, M, M), got "
                f"{maps.dtype} {np.shape(observation['map'])}"
            )
        if poses.shape[1] != 3 or not np.all(np.isfinite(poses)):
            raise ValueError(
                f"observation['map_pose'] must be finite (x, y, θ), got {observation['map_pose']!r}"
            )
        if states.shape[1] != len(STATE_FIELDS) or not np.all(np.isfinite(states)):
            raise ValueError(
                f"observation['state'] must be finite with {len(STATE_FIELDS)} entries per "
                f"row, got {observation['state']!r}"
            )
        scans = None
        if self.config.use_scan or self.config.local.scan_obstacles:
            if "scan" not in observation:
                raise ValueError(
                    f"use_scan / scan_obstacles need the observation's 'scan'; "
                    f"keys: {sorted(observation)}"
                )
            scans = np.asarray(observation["scan"], dtype=np.float64).reshape(n, -1)
            if scans.shape[1] != self.env_config.lidar.n_beams:
                raise ValueError(
                    f"observation['scan'] must have {self.env_config.lidar.n_beams} ranges "
                    f"per row, got shape {np.shape(observation['scan'])}"
                )
        tracks = None
        if "obstacles" in observation:
            width = OBSTACLE_SLOTS * len(OBSTACLE_FIELDS)
            tracks = np.asarray(observation["obstacles"], dtype=np.float64).reshape(n, -1)
            if tracks.shape[1] != width or not np.all(np.isfinite(tracks)):
                raise ValueError(
                    f"observation['obstacles'] must be finite with {width} entries per row, "
                    f"got shape {np.shape(observation['obstacles'])}"
                )
        elif self.config.local.use_velocities or self.config.local.track_obstacles:
            raise ValueError(
                "the local layer uses tracked obstacles; the observation has no 'obstacles'"
            )
        if state is None:
            memory = self.fresh_memory(n)
        else:
            memory = np.array(state, dtype=np.float64).reshape(-1, self.width)
            if memory.shape[0] != n:
                raise ValueError(f"state has {memory.shape[0]} rows for a batch of {n}")
        starts = episode_starts(episode_start, n)
        memory[starts] = self.fresh_memory(int(starts.sum()))
        actions = np.empty((n, 2), dtype=np.float32)
        for i in range(n):
            rows = None if tracks is None else tracks[i]
            actions[i], memory[i], diagnostics = self.decide(
                grids[i],
                maps[i],
                poses[i],
                states[i],
                memory[i],
                rows,
                None if scans is None else scans[i],
            )
            if i == 0:
                self.last_diagnostics = diagnostics
        return (actions[0] if single else actions), memory


__all__ = ["ROUTE_FIELDS", "GlobalPolicyConfig", "GlobalPotentialFieldPolicy"]
