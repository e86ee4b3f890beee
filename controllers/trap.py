"""Trap detection with a sub-goal escape (docs/ALGORITHMS.md §6.1), a small state machine.

The reference policy declares a trap when its goal distance has not shrunk by
``progress`` for ``stall_time`` seconds (farther than ``min_goal_distance`` from the goal).
The attraction then pulls for ``escape_time`` seconds towards the goal direction rotated
by ``escape_angle`` to the side where the repulsion already deflects the car from the
attraction (right if undecided); that side is kept for the whole escape.

The state is four floats, :data:`TRAP_FIELDS`, kept by the caller (SB3's ``state``);
:meth:`TrapDetector.update` advances them in place.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

TRAP_FIELDS: tuple[str, ...] = (
    "best_distance",  # smallest goal distance since the last progress [m] (inf: fresh)
    "stall_time",  # time without progress [s]
    "escape_time",  # remaining escape time [s]
    "escape_side",  # +1: the escape sub-goal lies left of the goal, −1: right
)
"""The trap detector's state, in order."""

_BEST, _STALL, _ESCAPE, _SIDE = range(len(TRAP_FIELDS))


def fresh_trap_state() -> NDArray[np.float64]:
    """The state of a new episode: no progress recorded, no escape."""
    state = np.zeros(len(TRAP_FIELDS))
    state[_BEST] = np.inf
    return state


def rotate(v: tuple[float, float], angle: float) -> tuple[float, float]:
    """The 2-vector ``v`` rotated counter-clockwise by ``angle`` [rad]."""
    c, s = math.cos(angle), math.sin(angle)
    return c * v[0] - s * v[1], s * v[0] + c * v[1]


@dataclass(frozen=True)
class TrapDetector:
    """Settings of the trap state machine (see the module docstring)."""

    stall_time: float
    """Time without progress that declares a trap [s]."""
    progress: float
    """Decrease of the goal distance that counts as progress [m]."""
    min_goal_distance: float
    """No trap is declared closer than this to the goal [m]."""
    escape_time: float
    """Duration of an escape [s]."""
    escape_angle: float
    """Rotation of the goal direction during an escape [rad], in (0, π)."""

    def update(
        self,
        state: NDArray[np.float64],
        goal_distance: float,
        f_rep: NDArray[np.float64],
        f_att: NDArray[np.float64],
        dt: float,
    ) -> bool:
        """Advance the state by one decision; returns whether an escape is under way.

        Args:
            state: The :data:`TRAP_FIELDS` values, updated in place.
            goal_distance: Distance to the goal now [m].
            f_rep: Repulsion on the front and rear points, summed.
            f_att: Attraction towards the goal.
            dt: Decision period [s].
        """
        state[_ESCAPE] = max(state[_ESCAPE] - dt, 0.0)
        if goal_distance < state[_BEST] - self.progress:
            state[_BEST] = goal_distance
            state[_STALL] = 0.0
        else:
            state[_STALL] += dt
        if (
            state[_STALL] >= self.stall_time - 0.5 * dt  # robust to summed dt
            and goal_distance > self.min_goal_distance
            and state[_ESCAPE] == 0.0
        ):
            # Escape on the side to which the repulsion already deflects the attraction.
            lateral = f_att[0] * f_rep[1] - f_att[1] * f_rep[0]
            state[_SIDE] = 1.0 if lateral > 0.0 else -1.0
            state[_ESCAPE] = self.escape_time
            state[_STALL] = 0.0
            state[_BEST] = goal_distance
        return bool(state[_ESCAPE] > 0.0)

    def sub_goal(
        self, goal: tuple[float, float], state: NDArray[np.float64]
    ) -> tuple[float, float]:
        """The escape sub-goal: ``goal`` rotated by ``escape_angle`` to the escape side."""
        return rotate(goal, state[_SIDE] * self.escape_angle)


__all__ = ["TRAP_FIELDS", "fresh_trap_state", "rotate", "TrapDetector"]
