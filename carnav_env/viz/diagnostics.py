"""A policy's diagnostics in a recording: the virtual-force arrows and the command plots.

A policy's ``last_diagnostics`` (see :mod:`controllers.base`) describe the step whose
observation it decided on. :class:`DiagnosticsColumns` keeps them until the recorder
sends its pending steps, then draws the forces (docs/ALGORITHMS.md §4.2-4.3) as arrows in the
estimated body frame (``world/estimate/forces``, ``local/forces``) and plots their
magnitudes (``plots/forces``) and the command (``plots/command``).

A global planner's diagnostics (``potential-field-global``, docs/ALGORITHMS.md §6.7) may add
``route`` (``(k, 2)`` body-frame vertices, empty without a route), ``lookahead`` (a
body-frame point or ``None``) and ``replanned`` (the reason, or ``None``): the route is
drawn as a line strip (``world/estimate/route``, ``local/route``), the look-ahead point as
a point (``.../lookahead``) and each replan as a line of ``log/replans`` (its reason and
``route_status``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, NamedTuple

import numpy as np
import rerun as rr
from numpy.typing import NDArray

from carnav_env.viz.columns import time_index

__all__ = [
    "FORCE_NAMES",
    "FORCE_POINTS",
    "DiagnosticsColumns",
    "RouteDiagnostics",
    "parse_diagnostics",
    "parse_route",
]

FORCE_NAMES: tuple[str, ...] = ("attractive", "repulsive_front", "repulsive_rear", "total")
"""Order of the arrows in ``world/estimate/forces`` and of the ``plots/forces`` series."""

FORCE_POINTS: tuple[str, ...] = ("front", "front", "rear", "front")
"""Application point (``diagnostics["points"]`` key) of each force in :data:`FORCE_NAMES`."""


def parse_diagnostics(diag: Mapping[str, Any]) -> NDArray[np.float64]:
    """Flatten a diagnostics dict to origins (4×2), forces (4×2), u1, u2, emergency.

    Args:
        diag: The dict with ``frame == "body"``, ``points`` ``front``/``rear`` and
            ``forces`` named as :data:`FORCE_NAMES`, each an (x, y) pair, and optional
            ``u1``, ``u2``, ``emergency`` (missing or ``None``: NaN).

    Returns:
        ``(19,)``: the application points of :data:`FORCE_NAMES` (see
        :data:`FORCE_POINTS`), the forces, then u1, u2, emergency.

    Raises:
        ValueError: on anything else, naming what is wrong.
    """
    if not isinstance(diag, Mapping):
        raise ValueError(f"diagnostics must be a dict or None, got {diag!r}")
    frame = diag.get("frame", "body")
    if frame != "body":
        raise ValueError(f"diagnostics frame={frame!r} is not supported; expected 'body'")
    points, forces = diag.get("points"), diag.get("forces")
    if not isinstance(points, Mapping) or not isinstance(forces, Mapping):
        raise ValueError(f"diagnostics need 'points' and 'forces' dicts, got keys {sorted(diag)}")
    try:
        front, rear = points["front"], points["rear"]
        vals = [
            front[0], front[1], front[0], front[1], rear[0], rear[1], front[0], front[1],
            *forces["attractive"][:2], *forces["repulsive_front"][:2],
            *forces["repulsive_rear"][:2], *forces["total"][:2],
            diag.get("u1", math.nan), diag.get("u2", math.nan), diag.get("emergency", math.nan),
        ]  # fmt: skip
        out = np.array([math.nan if v is None else v for v in vals], dtype=np.float64)
    except (KeyError, IndexError, TypeError, ValueError) as err:
        raise ValueError(
            f"malformed diagnostics ({err!r}); need points front/rear and forces "
            f"{'/'.join(FORCE_NAMES)} as (x, y) pairs, got {diag!r}"
        ) from None
    if out.shape != (19,) or not np.isfinite(out[:16]).all():
        raise ValueError(f"diagnostics points and forces must be finite (x, y) pairs: {diag!r}")
    return out


class RouteDiagnostics(NamedTuple):
    """The route entries of one step's diagnostics."""

    route: NDArray[np.float64]
    """``(k, 2)`` body-frame vertices [m] (empty: no route)."""
    lookahead: NDArray[np.float64] | None
    """Body-frame look-ahead point [m], or ``None``."""
    replan: str | None
    """``replan: <reason> -> <route_status>`` when the step replanned, else ``None``."""


def parse_route(diag: Mapping[str, Any]) -> RouteDiagnostics | None:
    """The route entries of a diagnostics dict, or ``None`` when it has no ``route``.

    Raises:
        ValueError: for a route that is not finite ``(k, 2)`` or a look-ahead point that
            is not a finite (x, y) pair.
    """
    if "route" not in diag:
        return None
    try:
        route = np.asarray(diag["route"], dtype=np.float64).reshape(-1, 2)
    except (TypeError, ValueError):
        route = np.full((1, 2), np.nan)
    if not np.isfinite(route).all():
        raise ValueError(f"diagnostics route must be finite (k, 2) vertices, got {diag['route']!r}")
    look = diag.get("lookahead")
    if look is not None:
        try:
            look = np.asarray(look, dtype=np.float64).reshape(2)
        except (TypeError, ValueError):
            look = np.full(2, np.nan)
        if not np.isfinite(look).all():
            raise ValueError(
                f"diagnostics lookahead must be a finite (x, y) or None, got {diag['lookahead']!r}"
            )
    why = diag.get("replanned")
    text = None if why is None else f"replan: {why} -> {diag.get('route_status', '?')}"
    return RouteDiagnostics(route, look, text)


class DiagnosticsColumns:
    """Diagnostics of pending steps, sent as columns after the steps they describe.

    Args:
        stream: The stream the columns go to.
        force_scale: Drawn arrow length per unit of virtual force [m per force unit].
        max_arrow_length: Drawn arrows are shortened to at most this [m] (direction kept).
    """

    def __init__(
        self, stream: rr.RecordingStream, *, force_scale: float, max_arrow_length: float
    ) -> None:
        self.stream = stream
        self.force_scale = force_scale
        self.max_arrow_length = max_arrow_length
        self._rows: list[tuple[int, float, NDArray[np.float64] | None]] = []
        self._routes: list[tuple[int, float, RouteDiagnostics]] = []
        self._shown = False  # arrows were drawn in this episode

    def begin_episode(self) -> None:
        """Start a new episode: no arrows are shown yet."""
        self._shown = False

    def __len__(self) -> int:
        return len(self._rows)

    def add(self, g_step: int, g_time: float, diagnostics: Mapping[str, Any] | None) -> None:
        """Buffer the diagnostics of the step at ``g_step``, ``g_time``.

        ``None`` clears the arrows at that step if any were shown in this episode.

        Raises:
            ValueError: on a malformed dict (see :func:`parse_diagnostics`).
        """
        if diagnostics is None:
            if self._shown:
                self._rows.append((g_step, g_time, None))
            return
        row = parse_diagnostics(diagnostics)
        route = parse_route(diagnostics)
        self._rows.append((g_step, g_time, row))
        if route is not None:
            self._routes.append((g_step, g_time, route))
        self._shown = True

    def clear(self) -> None:
        """Drop every pending row (after :meth:`send`)."""
        self._rows = []
        self._routes = []

    def _send_routes(self) -> None:
        """The route strips, look-ahead points and replan lines of the pending rows."""
        rows = self._routes
        if not rows:
            return
        rec = self.stream
        steps = np.array([r[0] for r in rows], dtype=np.int64)
        times = np.array([r[1] for r in rows])
        idx = time_index(steps, times)
        strips = [r[2].route.astype(np.float32) for r in rows if len(r[2].route) > 1]
        has_strip = np.array([int(len(r[2].route) > 1) for r in rows])
        if strips:
            cols = rr.LineStrips2D.columns(strips=strips).partition(has_strip)
        else:  # no route at any of these steps: clear the strip
            cols = rr.LineStrips2D.columns(strips=[np.zeros((0, 2))]).partition(
                np.zeros(len(rows), dtype=np.int64)
            )
        for entity in ("world/estimate/route", "local/route"):
            rec.send_columns(entity, indexes=idx, columns=cols)
        looks = [r[2].lookahead for r in rows if r[2].lookahead is not None]
        has_look = np.array([int(r[2].lookahead is not None) for r in rows])
        pts = np.array(looks, dtype=np.float32).reshape(-1, 2)
        cols = rr.Points2D.columns(positions=pts).partition(has_look)
        for entity in ("world/estimate/lookahead", "local/lookahead"):
            rec.send_columns(entity, indexes=idx, columns=cols)
        replans = [(r[0], r[1], r[2].replan) for r in rows if r[2].replan is not None]
        if replans:
            rec.send_columns(
                "log/replans",
                indexes=time_index(
                    np.array([r[0] for r in replans], dtype=np.int64),
                    np.array([r[1] for r in replans]),
                ),
                columns=rr.TextLog.columns(text=[r[2] for r in replans]),
            )

    def send(self) -> None:
        """Hand the pending rows to the stream: arrows, force magnitudes and commands."""
        self._send_routes()
        rows = self._rows
        if not rows:
            return
        rec = self.stream
        steps = np.array([r[0] for r in rows], dtype=np.int64)
        times = np.array([r[1] for r in rows])
        idx = time_index(steps, times)
        counts = np.array([0 if r[2] is None else 4 for r in rows])
        reported = [r[2] for r in rows if r[2] is not None]
        d = np.stack(reported) if reported else np.zeros((0, 19))
        origins = d[:, :8].reshape(-1, 2)  # (4m, 2): per row the points of FORCE_NAMES
        forces = d[:, 8:16].reshape(-1, 2)
        mag = np.hypot(forces[:, 0], forces[:, 1])
        shown = np.minimum(mag * self.force_scale, self.max_arrow_length)
        safe = np.where(mag > 0, mag, 1.0)
        vectors = forces * (shown / safe)[:, None]
        cols = rr.Arrows2D.columns(
            origins=origins.astype(np.float32), vectors=vectors.astype(np.float32)
        ).partition(counts)
        rec.send_columns("world/estimate/forces", indexes=idx, columns=cols)
        rec.send_columns("local/forces", indexes=idx, columns=cols)
        if reported:
            has = counts > 0
            m = len(reported)
            fidx = idx if has.all() else time_index(steps[has], times[has])
            rec.send_columns(
                "plots/forces",
                indexes=fidx,
                columns=rr.Scalars.columns(scalars=mag).partition(np.full(m, 4)),
            )
            rec.send_columns(
                "plots/command",
                indexes=fidx,
                columns=rr.Scalars.columns(scalars=d[:, 16:19].reshape(-1)).partition(
                    np.full(m, 3)
                ),
            )
