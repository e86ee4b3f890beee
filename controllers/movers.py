"""Moving tracks on the route planner's map window (docs/ALGORITHMS.md §6.7).

The tracked obstacles of the observation (``obstacles``, docs/ALGORITHMS.md §2.5) that move, as
window-frame discs with their velocity, where they were (their trail) and where they
will be (their sweep), for :mod:`controllers.global_policy`.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

from carnav_env.observation import OBSTACLE_INDEX, OBSTACLE_SLOTS

SWEEP_STEP = 0.25
"""Time step of trails and sweeps [s]."""


def moving_discs(
    obstacles: NDArray | None, pose: NDArray, moving_speed: float
) -> NDArray[np.float64]:
    """Window-frame discs ``(n, 5)`` (x, y, r, vx, vy) of the tracks at least this fast.

    Args:
        obstacles: The observation's ``obstacles`` (body frame), or ``None``.
        pose: The car's pose (x, y, θ) in the window [m, rad].
        moving_speed: Speed from which a track moves [m/s].
    """
    if obstacles is None:
        return np.zeros((0, 5))
    rows = np.asarray(obstacles, dtype=np.float64).reshape(OBSTACLE_SLOTS, -1)
    valid = rows[:, OBSTACLE_INDEX["valid"]] > 0.5
    if not valid.any():
        return np.zeros((0, 5))
    speed = np.hypot(rows[:, OBSTACLE_INDEX["vx"]], rows[:, OBSTACLE_INDEX["vy"]])
    rows = rows[valid & (speed >= moving_speed)]
    c, s = math.cos(pose[2]), math.sin(pose[2])
    bx, by = rows[:, OBSTACLE_INDEX["x"]], rows[:, OBSTACLE_INDEX["y"]]
    vx, vy = rows[:, OBSTACLE_INDEX["vx"]], rows[:, OBSTACLE_INDEX["vy"]]
    return np.column_stack(
        (
            pose[0] + c * bx - s * by,
            pose[1] + s * bx + c * by,
            rows[:, OBSTACLE_INDEX["radius"]],
            c * vx - s * vy,
            s * vx + c * vy,
        )
    )


def trail_discs(movers: NDArray[np.float64], trail_time: float) -> NDArray[np.float64]:
    """Discs ``(k, 3)`` (x, y, r) over each mover's last ``trail_time`` seconds (now included)."""
    steps = np.arange(0.0, trail_time + 1e-9, SWEEP_STEP)
    if len(movers) == 0:
        return np.zeros((0, 3))
    x, y, r, vx, vy = (movers[:, i : i + 1] for i in range(5))
    return np.column_stack(
        (
            (x - vx * steps).ravel(),
            (y - vy * steps).ravel(),
            np.broadcast_to(r, (len(movers), len(steps))).ravel(),
        )
    )


def mark_swept(
    occupied: NDArray[np.bool_], movers: NDArray[np.float64], horizon: float, cell: float
) -> None:
    """Mark the cells whose centre each mover's disc covers over the next ``horizon`` s."""
    if horizon <= 0 or len(movers) == 0:
        return
    ny, nx = occupied.shape
    for x, y, r, vx, vy in movers:
        for t in np.arange(0.0, horizon + 1e-9, SWEEP_STEP):
            cx, cy = x + vx * t, y + vy * t
            k = int(math.ceil(r / cell)) + 1
            c0, r0 = int(cx // cell), int(cy // cell)
            rows = np.arange(max(r0 - k, 0), min(r0 + k + 1, ny))
            cols = np.arange(max(c0 - k, 0), min(c0 + k + 1, nx))
            if len(rows) == 0 or len(cols) == 0:
                continue
            dy = (rows + 0.5) * cell - cy
            dx = (cols + 0.5) * cell - cx
            occupied[np.ix_(rows, cols)] |= dy[:, None] ** 2 + dx[None, :] ** 2 <= r * r


@numba.njit(cache=True)
def _mark_conflicts(
    occupied: NDArray[np.bool_],
    movers: NDArray[np.float64],
    car_x: float,
    car_y: float,
    speed: float,
    before: float,
    after: float,
    horizon: float,
    cell: float,
) -> None:
    ny, nx = occupied.shape
    steps = int(math.floor(horizon / SWEEP_STEP + 1e-9)) + 1
    for m in range(movers.shape[0]):
        x, y, r, vx, vy = movers[m, 0], movers[m, 1], movers[m, 2], movers[m, 3], movers[m, 4]
        k = int(math.ceil(r / cell)) + 1
        for i in range(steps):
            t = i * SWEEP_STEP
            cx, cy = x + vx * t, y + vy * t
            c0, r0 = int(math.floor(cx / cell)), int(math.floor(cy / cell))
            for row in range(max(r0 - k, 0), min(r0 + k + 1, ny)):
                py = (row + 0.5) * cell
                for col in range(max(c0 - k, 0), min(c0 + k + 1, nx)):
                    px = (col + 0.5) * cell
                    if (px - cx) ** 2 + (py - cy) ** 2 > r * r:
                        continue
                    arrival = math.hypot(px - car_x, py - car_y) / speed
                    if arrival - before <= t <= arrival + after:
                        occupied[row, col] = True


def mark_conflicts(
    occupied: NDArray[np.bool_],
    movers: NDArray[np.float64],
    car: tuple[float, float],
    speed: float,
    before: float,
    after: float,
    horizon: float,
    cell: float,
) -> None:
    """Mark the cells that a mover's disc covers about when the car could get there.

    Time-aware sweep (docs/ALGORITHMS.md §6.7): the car reaches a cell centre ``p`` no
    earlier than ``|p − car| / speed``; the cell is marked when a mover's disc covers
    ``p`` (at its tracked velocity, in steps of :data:`SWEEP_STEP`) at a time within
    ``before`` before to ``after`` after that arrival, and within ``horizon`` [s]. Cells a
    mover will have left before the car can get there (behind it) stay free, cells it will
    reach as the car arrives or later (in front of it: the car is often slower, never
    faster) are marked, so a route passes behind a crossing mover. Next to the car (earliest
    arrival within ``before``) this covers the plain sweep over the next ``after`` seconds.

    Args:
        occupied: ``(ny, nx)`` obstacle cells of the window, marked in place.
        movers: ``(n, 5)`` window-frame discs (x, y, r, vx, vy) (:func:`moving_discs`).
        car: The car's centre in the window [m].
        speed: The car's top speed [m/s].
        before: Margin before the earliest arrival [s].
        after: Margin after the earliest arrival [s].
        horizon: Longest look-ahead in time [s] (0: nothing marked).
        cell: Cell size [m].
    """
    if horizon <= 0 or len(movers) == 0:
        return
    _mark_conflicts(
        occupied,
        np.ascontiguousarray(movers, dtype=np.float64),
        float(car[0]),
        float(car[1]),
        float(speed),
        float(before),
        float(after),
        float(horizon),
        float(cell),
    )


__all__ = ["SWEEP_STEP", "mark_conflicts", "mark_swept", "moving_discs", "trail_discs"]
