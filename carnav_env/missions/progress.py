"""Progress along a mission: the active waypoint, arrivals, the distance left, the fence.

:class:`MissionProgress` is the one bookkeeping of a mission run, shared by the env
(:class:`carnav_env.env.CarNavEnv`) and the vehicle (:mod:`hw.adapter`), so both count a
waypoint as reached, and a fence as breached, by the same rule (docs/ALGORITHMS.md §5.5):

* the active waypoint ``k`` is reached when the car centre comes within its acceptance
  radius; the goal then moves on to waypoint ``k + 1``, and the mission is complete when
  the last one is reached;
* the fence is breached when the position lies less than ``margin`` inside it (the margin
  leaves room for the error of the pose estimate).

Everything is in tangent-plane metres (x east, y north).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from carnav_env.missions.model import Mission


class MissionProgress:
    """The state of one run of a :class:`~carnav_env.missions.Mission`.

    Args:
        mission: The mission.
        fence_margin: A position less than this far inside the fence is a breach [m].
    """

    def __init__(self, mission: Mission, fence_margin: float = 0.0) -> None:
        if not isinstance(mission, Mission):
            raise ValueError(f"MissionProgress.mission must be a Mission, got {mission!r}")
        if not (isinstance(fence_margin, (int, float)) and math.isfinite(fence_margin)):
            raise ValueError(
                f"MissionProgress.fence_margin={fence_margin!r} is invalid: must be finite"
            )
        self.mission = mission
        self.fence_margin = float(fence_margin)
        self.waypoints_xy: NDArray[np.float64] = mission.waypoints_xy
        self.radii: list[float] = mission.acceptance_radii.tolist()
        self._targets: list[tuple[float, float]] = [
            (float(x), float(y)) for x, y in self.waypoints_xy.tolist()
        ]
        legs = mission.leg_lengths.tolist()
        if mission.start is None:  # the start is waypoint 0: a leg of length 0 leads to it
            legs = [0.0, *legs]
        self.leg_lengths: list[float] = legs
        """Straight length of the leg ending at each waypoint [m] (0 for one at the start)."""
        self._after = [float(sum(legs[k + 1 :])) for k in range(len(legs))]
        self.reset()

    def reset(self) -> None:
        """Back to waypoint 0."""
        self.index = 0
        """The active waypoint (``n`` once the mission is complete)."""
        self.arrivals: list[float] = []
        """Time of each arrival so far [s] (the ``t`` passed to :meth:`update`)."""

    @property
    def n(self) -> int:
        """The number of waypoints."""
        return len(self._targets)

    @property
    def complete(self) -> bool:
        """Whether every waypoint has been reached."""
        return self.index >= self.n

    @property
    def target(self) -> tuple[float, float]:
        """The active waypoint (the last one once complete) [m]."""
        return self._targets[min(self.index, self.n - 1)]

    @property
    def radius(self) -> float:
        """The active waypoint's acceptance radius [m]."""
        return self.radii[min(self.index, self.n - 1)]

    @property
    def speed_limit(self) -> float:
        """Speed limit of the leg to the active waypoint [m/s] (``inf`` for none)."""
        return float(self.mission.speed_limits[min(self.index, self.n - 1)])

    def limit_speed(self, u1: float) -> float:
        """``u1`` clipped to ±:attr:`speed_limit` (forwards and in reverse) [m/s]."""
        lim = self.speed_limit
        return min(max(u1, -lim), lim)

    def update(self, x: float, y: float, t: float = 0.0) -> bool:
        """Advance past the active waypoint if (x, y) lies within its acceptance radius.

        At most one waypoint is passed per call (consecutive waypoints are farther apart
        than their radii, :class:`~carnav_env.missions.Mission`).

        Returns:
            Whether a waypoint was reached by this call.
        """
        if self.complete:
            return False
        tx, ty = self._targets[self.index]
        if math.hypot(x - tx, y - ty) > self.radii[self.index]:
            return False
        self.index += 1
        self.arrivals.append(float(t))
        return True

    def distance_left(self, x: float, y: float) -> float:
        """Distance to the active waypoint plus the legs after it [m] (0 once complete)."""
        if self.complete:
            return 0.0
        tx, ty = self._targets[self.index]
        return math.hypot(x - tx, y - ty) + self._after[self.index]

    def distance_along(self, x: float, y: float) -> float:
        """Route length covered [m]: the legs done, plus the active leg less what is left."""
        total = self._after[0] + self.leg_lengths[0]
        return max(0.0, total - self.distance_left(x, y))

    def clearance(self, x: float, y: float) -> float:
        """Signed distance from (x, y) to the fence, positive inside [m] (``inf``: no fence)."""
        fence = self.mission.fence
        return math.inf if fence is None else fence.clearance(x, y)

    def breached(self, x: float, y: float) -> bool:
        """Whether (x, y) lies less than ``fence_margin`` inside the fence (never without one)."""
        return self.clearance(x, y) < self.fence_margin


__all__ = ["MissionProgress"]
