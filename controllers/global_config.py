"""Settings of ``potential-field-global`` (docs/ALGORITHMS.md §6.7).

:class:`GlobalPolicyConfig`: the global layer's planner, the local layer (the reference
field), the route following, replanning, regulated speed and the treatment of moving tracks
of :mod:`controllers.global_policy`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from carnav_env.validate import check, in_range, is_number, positive
from controllers.planning import RoutePlannerConfig
from controllers.reference import PotentialFieldConfig


def _default_local() -> PotentialFieldConfig:
    return PotentialFieldConfig.dynamic(
        trap_detection=False,
        rho_0=1.0,
        eta=0.3,
        alpha_p=0.3,
        speed_governor=True,
        scan_obstacles=True,
        brake_continues_only=True,
    )


@dataclass(frozen=True)
class GlobalPolicyConfig:
    """Settings of ``potential-field-global`` (see :mod:`controllers.global_policy`)."""

    planner: RoutePlannerConfig = field(default_factory=RoutePlannerConfig)
    """Inflation and search of the global layer."""
    local: PotentialFieldConfig = field(default_factory=_default_local)
    """The local layer: the reference field with tracked obstacles and relative
    velocities, without its trap escape (the route replaces it)."""
    lookahead: float = 4.0
    """Distance of the look-ahead point along the route [m]; the attraction's pull
    ``2α_p·L`` at the default α_p asks for full speed from 4 m."""
    replan_period: float = 1.0
    """Plan again after this long [s] (also while there is no route)."""
    max_deviation: float = 1.5
    """Plan again when the car is farther than this from the route [m]."""
    goal_moved: float = 1.0
    """Plan again when the goal has moved this far since the plan [m]."""
    stall_time: float = 1.0
    """Standing still (the low-passed |u1| below ``stall_speed``) this long with a route
    flips the driving direction for ``hold_time`` [s]: a recovery (like nav2's back-up
    behaviour) that backs out of a dead end the route only noticed late, or of a creep
    against an obstacle that the emergency brake stops every other step, or drives on where
    backing up is blocked. While the flip holds, the attraction pulls to the look-ahead
    point mirrored across the car's lateral axis when that lies on the other side, so the
    car leaves in the flipped direction with its heading still turning towards the route."""
    stall_speed: float = 0.12
    """Low-passed speed below which the car counts as standing still [m/s]."""
    stall_filter: float = 0.5
    """Time constant of the low-passed speed [s]."""
    hold_time: float = 1.5
    """How long a flipped driving direction is held [s]."""
    slow_distance: float = 2.0
    """Regulated speed (as in nav2's regulated pure pursuit): nearer than this to an obstacle
    cell's centre the speed limit falls linearly [m] ..."""
    stop_distance: float = 0.6
    """... to ``min_speed`` at this distance [m]."""
    turn_radius: float = 3.0
    """... and it scales by R/this where the arc to the look-ahead point has a radius
    R below it [m] (a car at speed turns wider: the steering rate is limited)."""
    min_speed: float = 0.4
    """The regulated speed limit never falls below this [m/s]."""
    use_scan: bool = True
    """The current scan's returns (observation ``scan``) count as obstacle cells of the map
    window, besides those of the grid: what the laser sees now, even where the hits/seen
    grid has not (yet) labelled it, e.g. a face seen at a grazing angle, whose cells the
    passing beams keep marking as seen. (The local layer's ``scan_obstacles`` does the same
    for the repulsion, with the exact points.)"""
    sight_clearance: float = 0.6
    """The straight line from the car to the look-ahead point keeps this distance from
    obstacle-cell centres [m] (else a nearer point on the route is taken)."""
    reverse_below: float = -1.0
    """Follow the route in reverse while the look-ahead point lies behind the car by more
    than this (body x below it) [m]; forwards again once it lies ahead (body x > 0). In
    between, the last direction is kept. Forwards, the local layer never reverses (its
    repulsion brakes instead of backing the car into space its laser has not seen)."""
    predict_time: float = 1.0
    """Moving tracks are left out of the route's map where they are and drawn in where
    their disc goes (at their tracked velocity) from ``arrival_margin`` before to this long
    after the car could get there at top speed [s] (0: not drawn;
    :func:`controllers.movers.mark_conflicts`): next to the car that is their next this many
    seconds, farther ahead where they will be when the car arrives, so a route passes
    behind a crossing mover, not in front of it. A route they will cross is replanned."""
    arrival_margin: float = 0.5
    """Time before the car's earliest arrival at a cell from which a mover there counts [s]."""
    predict_horizon: float = 4.0
    """Movers are drawn out to this many seconds ahead at most [s]."""
    trail_time: float = 0.0
    """Moving tracks are left out of the route's map also where they were over the last this
    many seconds at their tracked velocity [s], except where the current scan sees
    something: the hits a mover leaves in the grid are not a wall. Off by default: the
    tracker also reports fast false tracks on static structure (up to 4.7 m/s seen in a
    trap layout), and with it the crossing group was no better (19 of 20)."""
    yield_time: float = 0.0
    """Yield to movers: where a moving track's disc will pass over the route ahead within
    this many seconds (at its tracked velocity) [s], the speed is capped so that braking at
    ``a_max`` stops ``yield_margin`` before that point of the route; 0: never yield. Not
    when the point is within ``yield_margin`` of the car (already in the mover's way: the
    car drives on out of it). Off by default, for the reason of ``trail_time``."""
    yield_margin: float = 1.5
    """Distance kept before a mover's path along the route [m]."""
    max_bearing: float = 1.0
    """The attraction pulls to the look-ahead point turned, about the car, to within this
    angle of the driving direction (body +x forwards, −x in reverse) [rad]: Bemporad's
    law drives at the projection of the desired velocity on the body axis, so a point
    abeam would turn the wheels with the car standing; turned, the car turns while it
    drives (and a stall's flip makes a three-point turn)."""

    def __post_init__(self) -> None:
        o = type(self).__name__
        check(
            isinstance(self.planner, RoutePlannerConfig),
            o,
            "planner",
            self.planner,
            "must be a RoutePlannerConfig",
        )
        check(
            isinstance(self.local, PotentialFieldConfig),
            o,
            "local",
            self.local,
            "must be a PotentialFieldConfig",
        )
        positive(o, lookahead=self.lookahead, replan_period=self.replan_period)
        positive(o, max_deviation=self.max_deviation, goal_moved=self.goal_moved)
        positive(o, sight_clearance=self.sight_clearance, stall_time=self.stall_time)
        positive(o, stall_speed=self.stall_speed, hold_time=self.hold_time)
        positive(o, stall_filter=self.stall_filter)
        positive(o, slow_distance=self.slow_distance, turn_radius=self.turn_radius)
        positive(o, min_speed=self.min_speed, yield_margin=self.yield_margin)
        check(
            is_number(self.trail_time) and 0.0 <= self.trail_time <= 30.0,
            o,
            "trail_time",
            self.trail_time,
            "must be a number in [0, 30]",
        )
        check(
            is_number(self.yield_time) and 0.0 <= self.yield_time <= 10.0,
            o,
            "yield_time",
            self.yield_time,
            "must be a number in [0, 10]",
        )
        in_range(o, "max_bearing", self.max_bearing, 0.0, math.pi)
        check(
            is_number(self.predict_time) and 0.0 <= self.predict_time <= 10.0,
            o,
            "predict_time",
            self.predict_time,
            "must be a number in [0, 10]",
        )
        for name in ("arrival_margin", "predict_horizon"):
            value = getattr(self, name)
            check(
                is_number(value) and 0.0 <= value <= 10.0,
                o,
                name,
                value,
                "must be a number in [0, 10]",
            )
        check(
            0 <= self.stop_distance < self.slow_distance,
            o,
            "stop_distance",
            self.stop_distance,
            f"must be in [0, slow_distance={self.slow_distance})",
        )
        check(
            is_number(self.reverse_below) and self.reverse_below <= 0.0,
            o,
            "reverse_below",
            self.reverse_below,
            "must be a number <= 0",
        )


__all__ = ["GlobalPolicyConfig"]
