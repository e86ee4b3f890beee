"""A policy's diagnostics in a recording: the virtual-force arrows and the command plots.

A policy's ``last_diagnostics`` (see :mod:`controllers.base`) describe the step whose
observation it decided on. :class:`DiagnosticsColumns` keeps them until the recorder
sends its pending steps, then draws the forces (ALGORITHMS §4.2-4.3) as arrows in the
estimated body frame (``world/estimate/forces``, ``local/forces``) and plots their
magnitudes (``plots/forces``) and the command (``plots/command``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import rerun as rr
from numpy.typing import NDArray

from carnav_env.viz.columns import time_index

__all__ = ["FORCE_NAMES", "FORCE_POINTS", "DiagnosticsColumns", "parse_diagnostics"]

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
        self._rows.append((g_step, g_time, parse_diagnostics(diagnostics)))
        self._shown = True

    def clear(self) -> None:
        """Drop every pending row (after :meth:`send`)."""
        self._rows = []

    def send(self) -> None:
        """Hand the pending rows to the stream: arrows, force magnitudes and commands."""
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
