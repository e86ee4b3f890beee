"""The speed governor of docs/ALGORITHMS.md §3.5: speeds from which braking stops short.

A pure function of the field's application points, their directions of travel and the
obstacle discs; :class:`controllers.reference.ReferencePolicy` applies it when its
``speed_governor`` option is on.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import ArrayLike

from carnav_env.validate import positive


def speed_governor(
    points: ArrayLike,
    directions: ArrayLike,
    cells: ArrayLike,
    cell_radii: ArrayLike,
    body_radius: float,
    *,
    a_max: float,
    margin: float,
    eps: float = 0.05,
) -> tuple[float, float]:
    """§3.5's speed governor: the speeds from which braking stops short of every obstacle.

    An application point moving with velocity ``u1·e`` (``e`` per point, for u1 = 1)
    closes in on an obstacle disc at ``v_RO = u1·(eᵀn_RO)``; braking at ``a_max`` stops
    that approach within the room ``ρ_s − margin`` when
    ``|v_RO| ≤ sqrt(2a_max·max(ρ_s − margin, ε))`` (``ρ_s = d_RO − r − r_b``; the floor ε
    lets a car already inside the margin creep along an obstacle it barely closes in on,
    the emergency brake of §3.5 still guards contact). Over all points and discs ahead
    (``eᵀn_RO > 0``) this bounds u1 from above; over those behind it bounds the reverse
    speed.

    Args:
        points: ``(P, 2)`` application points [m].
        directions: ``(P, 2)`` their velocity per unit u1 (e.g. ``(cos φ, sin φ)`` for the
            front axle and ``(cos φ, 0)`` for the rear one, in the body frame).
        cells: ``(K, 2)`` obstacle disc centres [m].
        cell_radii: ``(K,)`` their radii [m].
        body_radius: r_b [m].
        a_max: Deceleration [m/s²].
        margin: Clearance kept after braking, d_safe [m].
        eps: Floor ε on the room [m].

    Returns:
        ``(forward, reverse)``: u1 ≤ forward and −u1 ≤ reverse [m/s] (``inf`` if unbounded).
    """
    positive("speed_governor", a_max=a_max, eps=eps)
    pts = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2)
    dirs = np.ascontiguousarray(directions, dtype=np.float64).reshape(-1, 2)
    cel = np.ascontiguousarray(cells, dtype=np.float64).reshape(-1, 2)
    rad = np.ascontiguousarray(cell_radii, dtype=np.float64).reshape(-1)
    if len(cel) == 0:
        return math.inf, math.inf
    forward, reverse = _governor(
        pts, dirs, cel, rad, float(body_radius), float(a_max), float(margin), float(eps)
    )
    return float(forward), float(reverse)


@numba.njit(cache=True)
def _governor(pts, dirs, cel, rad, body_radius, a_max, margin, eps):  # type: ignore[no-untyped-def]
    forward, reverse = math.inf, math.inf
    for p in range(pts.shape[0]):
        for k in range(cel.shape[0]):
            rx, ry = cel[k, 0] - pts[p, 0], cel[k, 1] - pts[p, 1]
            d = np.hypot(rx, ry)
            closing = (rx * dirs[p, 0] + ry * dirs[p, 1]) / max(d, 1e-12)
            if closing == 0.0:
                continue
            room = max(d - rad[k] - body_radius - margin, eps)
            limit = np.sqrt(2.0 * a_max * room) / abs(closing)
            if closing > 0.0:
                forward = min(forward, limit)
            else:
                reverse = min(reverse, limit)
    return forward, reverse


__all__ = ["speed_governor"]
