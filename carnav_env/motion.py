"""Motion of moving obstacles and targets: pure functions of time.

Every motion is a frozen dataclass with vectorised ``position(t)`` and
``velocity(t)`` (``t`` a scalar or an array of times [s], results ``(..., 2)`` [m],
[m/s]). Random walks are sampled once, when the layout is drawn, into a
piecewise-linear path, so a layout's motion is deterministic afterwards.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from carnav_env.validate import check, non_negative


def _is_real(value: object) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)


class Motion(Protocol):
    """A planar trajectory."""

    def position(self, t: ArrayLike) -> NDArray[np.float64]:
        """Position(s) at time(s) ``t`` [m]."""
        ...

    def velocity(self, t: ArrayLike) -> NDArray[np.float64]:
        """Velocity (or velocities) at time(s) ``t`` [m/s]."""
        ...


@dataclass(frozen=True)
class Static:
    """Not moving."""

    point: tuple[float, float]

    def position(self, t: ArrayLike) -> NDArray[np.float64]:
        """The fixed point."""
        t = np.asarray(t, dtype=np.float64)
        return np.broadcast_to(np.asarray(self.point, dtype=np.float64), t.shape + (2,)).copy()

    def velocity(self, t: ArrayLike) -> NDArray[np.float64]:
        """Zero."""
        return np.zeros(np.shape(t) + (2,))


@dataclass(frozen=True)
class LinearMotion:
    """Constant velocity from ``origin`` at t = 0."""

    origin: tuple[float, float]
    """Position at t = 0 [m]."""
    velocity_xy: tuple[float, float]
    """Constant velocity [m/s]."""

    def __post_init__(self) -> None:
        for name in ("origin", "velocity_xy"):
            v = getattr(self, name)
            ok = np.shape(v) == (2,) and all(_is_real(c) and math.isfinite(c) for c in v)
            check(ok, "LinearMotion", name, v, "must be two finite numbers")

    def position(self, t: ArrayLike) -> NDArray[np.float64]:
        """Origin + v·t."""
        t = np.asarray(t, dtype=np.float64)[..., None]
        return np.asarray(self.origin) + t * np.asarray(self.velocity_xy)

    def velocity(self, t: ArrayLike) -> NDArray[np.float64]:
        """The constant velocity."""
        return np.broadcast_to(np.asarray(self.velocity_xy, float), np.shape(t) + (2,)).copy()


@dataclass(frozen=True, eq=False)
class PathMotion:
    """Constant speed along a polyline of waypoints.

    ``mode`` says what happens at the last waypoint: ``stop`` there, ``loop`` back
    to the first (a closed patrol), or ``bounce`` back along the path.
    """

    waypoints: NDArray[np.float64]
    """``(K, 2)`` waypoints [m], K ≥ 2, consecutive ones distinct."""
    speed: float
    """Speed along the path [m/s]."""
    mode: Literal["stop", "loop", "bounce"] = "bounce"

    def __post_init__(self) -> None:
        w = np.asarray(self.waypoints, dtype=np.float64).reshape(-1, 2)
        if self.mode == "loop":
            w = np.vstack([w, w[:1]])
        o = type(self).__name__
        ok = w.shape[0] >= 2 and bool(np.all(np.isfinite(w)))
        check(ok, o, "waypoints", w.tolist(), "must be >= 2 finite points")
        seg = np.linalg.norm(np.diff(w, axis=0), axis=1)
        check(bool(np.all(seg > 0)), o, "waypoints", w.tolist(), "has repeated consecutive points")
        non_negative(o, speed=self.speed)
        modes = ("stop", "loop", "bounce")
        check(self.mode in modes, o, "mode", self.mode, "must be stop, loop or bounce")
        object.__setattr__(self, "waypoints", w)
        object.__setattr__(self, "_cum", np.concatenate([[0.0], np.cumsum(seg)]))

    def _arc(self, t: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Arc length along the path and the direction sign (+1 forward, −1 back)."""
        total = self._cum[-1]
        s = np.asarray(t, dtype=np.float64) * self.speed
        if self.mode == "stop":
            return np.minimum(s, total), np.where(s < total, 1.0, 0.0)
        if self.mode == "loop":
            return np.mod(s, total), np.ones_like(s)
        phase = np.mod(s, 2 * total)
        back = phase > total
        return np.where(back, 2 * total - phase, phase), np.where(back, -1.0, 1.0)

    def position(self, t: ArrayLike) -> NDArray[np.float64]:
        """Position at arc length speed·t (folded by ``mode``)."""
        s, _ = self._arc(t)
        w = self.waypoints
        return np.stack([np.interp(s, self._cum, w[:, 0]), np.interp(s, self._cum, w[:, 1])], -1)

    def velocity(self, t: ArrayLike) -> NDArray[np.float64]:
        """Speed × the current segment's unit direction (× −1 on the way back)."""
        s, sign = self._arc(t)
        w = self.waypoints
        seg = np.clip(np.searchsorted(self._cum, s, side="right") - 1, 0, len(w) - 2)
        d = w[seg + 1] - w[seg]
        d = d / np.linalg.norm(d, axis=-1, keepdims=True)
        return d * (self.speed * sign)[..., None]


def random_walk(
    rng: np.random.Generator,
    start: ArrayLike,
    max_speed: float,
    bounds: tuple[float, float, float, float],
    legs: int = 20,
    leg_length: tuple[float, float] = (2.0, 6.0),
) -> PathMotion:
    """A random walk with bounded speed, sampled now as a bouncing path inside ``bounds``."""
    x0, y0, x1, y1 = bounds
    p = np.asarray(start, dtype=np.float64)
    pts = [p]
    for _ in range(legs):
        for _attempt in range(20):
            a = rng.uniform(-math.pi, math.pi)
            q = p + rng.uniform(*leg_length) * np.array([math.cos(a), math.sin(a)])
            if x0 <= q[0] <= x1 and y0 <= q[1] <= y1:
                break
        else:
            q = np.array([(x0 + x1) / 2, (y0 + y1) / 2])
        pts.append(q)
        p = q
    speed = float(rng.uniform(0.3, 1.0) * max_speed)
    return PathMotion(np.array(pts), speed, "bounce")
