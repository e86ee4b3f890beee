"""Episodes in rerun: a recorder on an explicit ``RecordingStream``, its blueprint and a wrapper.

Nothing here touches rerun's global stream: every call goes through the
``rerun.RecordingStream`` the recorder was given (STYLE §14). Rendering only
consumes state (STYLE §8): the recorder reads poses, scans and grids and never
feeds anything back into the env.

**Frames (ALGORITHMS §1.3).** The world frame is ENU-planar (x east, y north,
heading counter-clockwise from +x). rerun's 2D view draws +y downwards, so the
entity ``world`` carries a static ``Transform3D(scale=[1, -1, 1])``: seen from the
view origin ``/`` the map has +y up and labels stay readable. The local view does
the same with ``local``, whose frame is the body frame of the *estimated* car
centre (x forward to the right, y left upwards).

**Entity tree.** ``[S]`` static (logged once per recording), ``[E]`` once per
episode at its first step, ``[T]`` per logged step, ``[G]`` every ``grid_every``
steps, ``[D]`` when the policy reports diagnostics.

====================================  ======================================================
``world``                             [S] y-flip transform
``world/bounds``                      [E] arena rectangle (thick when it has walls)
``world/obstacles/circles``           [E] disc outlines (ground truth)
``world/obstacles/polygons``          [E] polygon outlines (ground truth)
``world/target``, ``world/start``     [E] target disc (radius = goal tolerance), start point
``world/grid``                        [E] transform ``translation=(x_min, y_min)``,
                                      ``scale=cell``; [G] ``Image`` of the global probability
                                      of occurrence (ALGORITHMS §2.1, §2.3), row = iy, col = ix,
                                      value = round(255·P)
``world/grid_extent``                 [E] outline of the global grid
``world/car``                         [T] true car-centre pose (translation + rotation)
``world/car/footprint``               [S] body rectangle and rear wheels (car frame)
``world/car/heading``                 [S] arrow along the body x axis
``world/car/lidar_mount``             [S] scanner position (``LidarConfig.mount_x/y``)
``world/car/front_wheels``            [T] front wheels turned by the steering angle φ
``world/estimate``                    [T] GNSS + IMU estimated car-centre pose
``world/estimate/marker``             [S] dot at the estimated car centre
``world/estimate/local_window``       [S] local grid window (ALGORITHMS §2.2, its placement)
``world/estimate/forces``             [D] arrows: attractive and front repulsive at the front
                                      axle point, rear repulsive at the rear axle point, total
                                      at the front axle point (ALGORITHMS §4.2-4.3)
``world/lidar/hits``                  [T] the perception's world points of valid returns
``world/trajectory``                  [T] segment from the previous logged pose (the blueprint
                                      shows this entity with all history up to the cursor)
``local``                             [S] y-flip transform
``local/grid``                        [T] ``Image`` of the observation crop (1, S, S); cell
                                      (r, c) centred at x_b = (c + ½ − S/2)·cell,
                                      y_b = (r + ½ − S/2)·cell (see :mod:`carnav_env.observation`)
``local/car``, ``local/window``       [S] footprint and local grid window in the body frame
``local/lidar/hits``                  [T] the same hits in the estimated body frame
``local/forces``                      [D] the same arrows as ``world/estimate/forces``
``plots/speed``, ``plots/steer``      [T] u1 [m/s], φ [rad]
``plots/distance_to_goal``            [T] [m]
``plots/reward``                      [T] named reward terms (``info["reward_terms"]``) + total
``plots/forces``                      [D] magnitudes |F_att|, |F_rep,f|, |F_rep,r|, |F|
``plots/command``                     [D] u1 [m/s], u2 = β̇ [rad/s], emergency (0/1)
``episode/info``                      [E] text: episode number, scenario summary
====================================  ======================================================

**Timelines.** ``step`` (sequence): decision index, 0 at the first reset;
``sim_time`` (duration [s]): simulated time. For a single episode they are the env's own
step count and ``info["sim_time"]``. Further episodes of the same recording continue
both (episode k starts one step and one decision period after episode k−1 ended), so
episodes follow each other on the time line; ``episode/info`` names the current one.

**Cost.** Per-step values go into small buffers and reach the stream as columns
(``send_columns``) every ``batch_steps`` steps, every ``flush_interval_s`` seconds of
wall time, at the end of an episode and on :meth:`EpisodeRecorder.flush`; see
``benchmarks/recorder_bench.py`` for the measured ms per step.

**Crash safety.** A Python exception or Ctrl-C (``KeyboardInterrupt``) inside
``RecordEpisode.step``/``reset`` flushes everything buffered before it propagates;
an interpreter exit (an uncaught exception included) flushes and closes every open
recorder through ``atexit``; so the ``.rrd`` holds every step logged so far. A hard
kill (SIGKILL) loses at most what was logged in the last ``flush_interval_s`` (and at
most ``batch_steps`` steps), plus rerun's 0.2 s batcher tick; what was written still
reads (rerun warns that the footer is missing).
"""

from __future__ import annotations

import atexit
import dataclasses
import functools
import math
import os
import sys
import time
import warnings
import weakref
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import gymnasium as gym
import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from numpy.typing import ArrayLike, NDArray

from carnav_env.config import CarNavConfig
from carnav_env.validate import invalid

__all__ = [
    "FORCE_NAMES",
    "FORCE_POINTS",
    "EpisodeRecorder",
    "RecordEpisode",
    "RecorderConfig",
    "has_display",
    "make_blueprint",
    "open_recorder",
]

FORCE_NAMES: tuple[str, ...] = ("attractive", "repulsive_front", "repulsive_rear", "total")
"""Order of the arrows in ``world/estimate/forces`` and of the ``plots/forces`` series."""

FORCE_POINTS: tuple[str, ...] = ("front", "front", "rear", "front")
"""Application point (``diagnostics["points"]`` key) of each force in :data:`FORCE_NAMES`."""

# colours (RGBA)
_C_OBST = (180, 180, 190, 255)
_C_WALL = (140, 140, 150, 255)
_C_TARGET = (40, 200, 80, 140)
_C_START = (200, 200, 200, 255)
_C_CAR = (60, 140, 230, 255)
_C_WHEEL = (235, 235, 235, 255)
_C_EST = (250, 200, 40, 255)
_C_HIT = (240, 60, 60, 255)
_C_TRAJ = (60, 140, 230, 255)
_C_EXTENT = (90, 90, 110, 255)
_C_FORCES = ((40, 200, 80, 255), (240, 120, 40, 255), (200, 60, 200, 255), (250, 250, 250, 255))

# columns of the per-step state buffer
_X, _Y, _TH, _EX, _EY, _ETH, _STEER, _SPEED, _DIST, _REWARD = range(10)
_NSTATE = 10


class GridSpecLike(Protocol):
    """What the recorder reads of ``carnav_env.perception.GridSpec``."""

    x_min: float
    y_min: float
    cell: float
    nx: int
    ny: int


class LayoutLike(Protocol):
    """What the recorder reads of ``carnav_env.scenarios.Layout``."""

    circles: NDArray[np.float64]
    polygons: tuple[NDArray[np.float64], ...]
    start: tuple[float, float, float]
    target: tuple[float, float]
    bounds: tuple[float, float, float, float]


@dataclass(frozen=True)
class RecorderConfig:
    """How much an :class:`EpisodeRecorder` logs and how often it hands data to rerun."""

    grid_every: int = 10
    """Log the global probability grid at most every this many steps (and at episode ends)."""
    batch_steps: int = 128
    """Send the buffered steps to the stream once this many are pending."""
    flush_interval_s: float = 1.0
    """... or once the oldest pending step is this old [s wall time]; bounds what a hard kill
    loses and the lag of a live viewer."""
    force_scale: float = 0.5
    """Drawn arrow length per unit of virtual force [m per force unit]."""
    max_arrow_length: float = 5.0
    """Drawn arrows are shortened to at most this [m] (direction kept; the exact magnitudes
    are in ``plots/forces``)."""
    hit_radius: float = 0.08
    """Radius of a drawn lidar hit [m]."""
    local_hits: bool = True
    """Also log the hits in the estimated body frame (``local/lidar/hits``)."""

    def __post_init__(self) -> None:
        o = type(self).__name__
        for name in ("grid_every", "batch_steps"):
            v = getattr(self, name)
            if not (isinstance(v, int) and not isinstance(v, bool) and v >= 1):
                raise invalid(o, name, v, "must be an integer >= 1")
        for name in ("flush_interval_s", "force_scale", "max_arrow_length", "hit_radius"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise invalid(o, name, v, "must be a finite number > 0")
        if not isinstance(self.local_hits, bool):
            raise invalid(o, "local_hits", self.local_hits, "must be a bool")


# --------------------------------------------------------------------------- geometry helpers
def _closed(points: NDArray) -> NDArray[np.float32]:
    p = np.asarray(points, dtype=np.float32).reshape(-1, 2)
    return np.vstack([p, p[:1]])


def _rect(cx: float, cy: float, length: float, width: float) -> NDArray[np.float32]:
    hl, hw = 0.5 * length, 0.5 * width
    return _closed([[cx + hl, cy + hw], [cx - hl, cy + hw], [cx - hl, cy - hw], [cx + hl, cy - hw]])


def _circle(cx: float, cy: float, r: float, n: int = 48) -> NDArray[np.float32]:
    a = np.linspace(0.0, 2.0 * np.pi, n + 1)
    return np.stack([cx + r * np.cos(a), cy + r * np.sin(a)], axis=1).astype(np.float32)


def _quat_z(theta: NDArray[np.float64]) -> NDArray[np.float64]:
    """Quaternions (x, y, z, w) of rotations by ``theta`` about +z."""
    q = np.zeros((theta.shape[0], 4))
    q[:, 2] = np.sin(0.5 * theta)
    q[:, 3] = np.cos(0.5 * theta)
    return q


def _window_corners(config: CarNavConfig) -> NDArray[np.float32]:
    """Local grid window in the body frame (ALGORITHMS §2.2: o_x = 0 or L_x/2)."""
    g = config.grid
    ox = 0.0 if g.placement == "centred" else 0.5 * g.local_length
    return _rect(ox, 0.0, g.local_length, g.local_width)


class _WheelModel:
    """Cosmetic wheel rectangles of the Ackermann car (ALGORITHMS §4.1: front at +ℓ/2)."""

    def __init__(self, config: CarNavConfig) -> None:
        v = config.vehicle
        self.wheel_length = 0.25 * v.length
        self.wheel_width = 0.12 * v.width
        self.front_x = 0.5 * v.wheelbase
        self.rear_x = -0.5 * v.wheelbase
        self.y = 0.5 * v.width - 0.5 * self.wheel_width
        self.base = _rect(0.0, 0.0, self.wheel_length, self.wheel_width).astype(np.float64)

    def rear(self) -> list[NDArray[np.float32]]:
        return [(self.base + [self.rear_x, s * self.y]).astype(np.float32) for s in (1.0, -1.0)]

    def front(self, steer: NDArray[np.float64]) -> NDArray[np.float32]:
        """``(2n, 5, 2)`` strips: left and right front wheel of each row, turned by φ."""
        c, s = np.cos(steer)[:, None], np.sin(steer)[:, None]
        bx, by = self.base[:, 0][None, :], self.base[:, 1][None, :]
        rx, ry = c * bx - s * by, s * bx + c * by  # (n, 5)
        out = np.empty((steer.shape[0], 2, self.base.shape[0], 2), dtype=np.float32)
        for k, side in enumerate((1.0, -1.0)):
            out[:, k, :, 0] = rx + self.front_x
            out[:, k, :, 1] = ry + side * self.y
        return out.reshape(-1, self.base.shape[0], 2)


# --------------------------------------------------------------------------- blueprint
def make_blueprint(
    bounds: tuple[float, float, float, float] | None = None,
    local_extent: float | None = None,
) -> rrb.Blueprint:
    """The default layout: a top-down map, the local grid and the time-series plots.

    Args:
        bounds: World ``(x_min, y_min, x_max, y_max)`` the map opens on [m]; ``None`` lets
            the viewer fit the data.
        local_extent: Half-size of the local view around the car [m]; ``None`` fits the data.

    Returns:
        A blueprint with the map (top left) beside the local grid (top right), above four
        plots: speed & steering, virtual force magnitudes, planner command, reward terms.
    """
    history = rrb.VisibleTimeRanges(
        [
            rrb.VisibleTimeRange(
                tl,
                start=rrb.TimeRangeBoundary.infinite(),
                end=rrb.TimeRangeBoundary.cursor_relative(),
            )
            for tl in ("step", "sim_time")
        ]
    )
    map_bounds = None
    if bounds is not None:
        x0, y0, x1, y1 = (float(b) for b in bounds)
        # visual bounds live in the view-origin frame, where y is flipped
        map_bounds = rrb.VisualBounds2D(x_range=[x0, x1], y_range=[-y1, -y0])
    local_bounds = None
    if local_extent is not None:
        e = float(local_extent)
        local_bounds = rrb.VisualBounds2D(x_range=[-e, e], y_range=[-e, e])
    return rrb.Blueprint(
        rrb.Vertical(
            rrb.Horizontal(
                rrb.Spatial2DView(
                    name="top-down map",
                    origin="/",
                    contents="/world/**",
                    visual_bounds=map_bounds,
                    overrides={"world/trajectory": history},
                ),
                rrb.Spatial2DView(
                    name="local grid (estimated body frame)",
                    origin="/",
                    contents="/local/**",
                    visual_bounds=local_bounds,
                ),
                column_shares=[3, 2],
            ),
            rrb.Horizontal(
                rrb.TimeSeriesView(
                    name="speed [m/s] & steering [rad]",
                    contents=["/plots/speed", "/plots/steer"],
                ),
                rrb.TimeSeriesView(name="virtual forces", contents=["/plots/forces"]),
                rrb.TimeSeriesView(name="planner command", contents=["/plots/command"]),
                rrb.TimeSeriesView(name="reward terms", contents=["/plots/reward"]),
            ),
            row_shares=[5, 2],
        ),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed", timeline="step", play_state="following"),
    )


# --------------------------------------------------------------------------- recorder
def _close_at_exit(ref: weakref.ReferenceType[EpisodeRecorder]) -> None:
    recorder = ref()
    if recorder is not None:
        recorder.close()


class EpisodeRecorder:
    """Logs CarNav episodes to an explicit ``rerun.RecordingStream`` (never the global one).

    Feed it explicit arrays: :meth:`begin_episode` once per episode, then
    :meth:`log_step` for each step to record (strictly increasing ``step``) and, when a
    policy reports them, :meth:`log_diagnostics`. :class:`RecordEpisode` does all of this
    for a Gymnasium env; the hardware adapter can call it directly.

    The recorder owns its stream: :meth:`close` (also on ``with`` exit and at interpreter
    exit) flushes, then disconnects it, which completes the ``.rrd`` file. See the module
    docstring for the entity tree, the timelines and the crash guarantees.

    Args:
        stream: The stream to log to, with its sinks already set (see :func:`open_recorder`).
        config: What to log and how often.
    """

    def __init__(self, stream: rr.RecordingStream, config: RecorderConfig | None = None) -> None:
        if not isinstance(stream, rr.RecordingStream):
            raise TypeError(f"stream must be a rerun.RecordingStream, got {stream!r}")
        if config is None:
            config = RecorderConfig()
        if not isinstance(config, RecorderConfig):
            raise TypeError(f"config must be a RecorderConfig, got {config!r}")
        self.stream = stream
        self.config = config
        self.path: Path | None = None
        self._closed = False
        self._episode = -1
        self._step_offset = 0
        self._time_offset = 0.0
        self._last_step = -1  # global index of the last logged step
        self._last_time = -math.inf
        self._next_step = 0  # the first global step a new episode may use
        self._next_time = 0.0
        self._last_grid_step: int | None = None
        self._last_xy: NDArray[np.float64] | None = None
        self._forces_seen = False
        self._reward_names: tuple[str, ...] | None = None
        self._wheels: _WheelModel | None = None
        self._statics_done = False
        self._formats: dict[str, tuple[int, ...]] = {}
        self._n_steps = 0
        self._alloc()
        self._hook = functools.partial(_close_at_exit, weakref.ref(self))
        atexit.register(self._hook)

    # ------------------------------------------------------------------ properties
    @property
    def closed(self) -> bool:
        """Whether :meth:`close` has run."""
        return self._closed

    @property
    def episode(self) -> int:
        """Index of the current episode (−1 before the first :meth:`begin_episode`)."""
        return self._episode

    @property
    def steps_logged(self) -> int:
        """Number of :meth:`log_step` calls over the recording's lifetime."""
        return self._n_steps

    @property
    def last_step(self) -> int:
        """Global ``step`` index of the last logged step (−1 before any)."""
        return self._last_step

    def global_step(self, episode_step: int) -> int:
        """The ``step`` timeline value of step ``episode_step`` of the current episode."""
        return self._step_offset + int(episode_step)

    # ------------------------------------------------------------------ buffers
    def _alloc(self) -> None:
        n = self.config.batch_steps
        self._n = 0
        self._t_first = 0.0
        self._steps = np.zeros(n, dtype=np.int64)
        self._times = np.zeros(n, dtype=np.float64)
        self._state = np.full((n, _NSTATE), np.nan)
        self._hits: list[NDArray[np.float32] | None] = [None] * n
        self._crops: list[NDArray[np.uint8] | None] = [None] * n
        self._terms: list[Mapping[str, float] | None] = [None] * n
        self._grids: list[tuple[int, NDArray[np.uint8]]] = []
        self._diag_rows: list[tuple[int, float, NDArray[np.float64] | None]] = []

    # ------------------------------------------------------------------ episode
    def _ensure_open(self) -> None:
        if self._closed:
            raise RuntimeError("this EpisodeRecorder is closed; open a new one")

    def _log_statics(self, config: CarNavConfig) -> None:
        """Layout-independent entities: frames, car footprint, styles, series names."""
        rec = self.stream
        v = config.vehicle
        wheels = _WheelModel(config)
        self._wheels = wheels
        flip = rr.Transform3D(scale=[1.0, -1.0, 1.0])
        rec.log("world", flip, static=True)
        rec.log("local", flip, static=True)
        body = [_rect(0.0, 0.0, v.length, v.width), *wheels.rear()]
        rec.log(
            "world/car/footprint",
            rr.LineStrips2D(body, colors=[_C_CAR, _C_WHEEL, _C_WHEEL], radii=0.03),
            static=True,
        )
        rec.log(
            "world/car/heading",
            rr.Arrows2D(origins=[[0.0, 0.0]], vectors=[[0.5 * v.length, 0.0]], colors=[_C_CAR]),
            static=True,
        )
        rec.log(
            "world/car/lidar_mount",
            rr.Points2D(
                [[config.lidar.mount_x, config.lidar.mount_y]], radii=0.06, colors=[_C_HIT]
            ),
            static=True,
        )
        rec.log(
            "world/car/front_wheels",
            rr.LineStrips2D.from_fields(colors=[_C_WHEEL], radii=0.03),
            static=True,
        )
        window = _window_corners(config)
        rec.log(
            "world/estimate/local_window",
            rr.LineStrips2D([window], colors=[_C_EST], radii=0.04),
            static=True,
        )
        rec.log(
            "world/estimate/marker",
            rr.Points2D([[0.0, 0.0]], radii=0.12, colors=[_C_EST]),
            static=True,
        )
        rec.log(
            "world/lidar/hits",
            rr.Points2D.from_fields(radii=self.config.hit_radius, colors=[_C_HIT]),
            static=True,
        )
        rec.log(
            "world/trajectory",
            rr.LineStrips2D.from_fields(radii=0.05, colors=[_C_TRAJ]),
            static=True,
        )
        arrow_style = rr.Arrows2D.from_fields(colors=list(_C_FORCES), radii=0.05)
        rec.log("world/estimate/forces", arrow_style, static=True)
        rec.log("local/forces", arrow_style, static=True)
        rec.log(
            "local/car",
            rr.LineStrips2D(body, colors=[_C_EST, _C_WHEEL, _C_WHEEL], radii=0.03),
            static=True,
        )
        rec.log(
            "local/window",
            rr.LineStrips2D([window], colors=[_C_EST], radii=0.04),
            static=True,
        )
        rec.log(
            "local/lidar/hits",
            rr.Points2D.from_fields(radii=self.config.hit_radius, colors=[_C_HIT]),
            static=True,
        )
        cell, s = config.grid.cell, config.grid.crop_size
        rec.log(
            "local/grid",
            rr.Transform3D(
                translation=[-0.5 * s * cell, -0.5 * s * cell, 0.0], scale=[cell, cell, 1]
            ),
            static=True,
        )
        rec.log("plots/speed", rr.SeriesLines(names=["speed u1 [m/s]"]), static=True)
        rec.log("plots/steer", rr.SeriesLines(names=["steering φ [rad]"]), static=True)
        rec.log("plots/distance_to_goal", rr.SeriesLines(names=["distance [m]"]), static=True)
        rec.log(
            "plots/forces",
            rr.SeriesLines(names=[f"|{n}|" for n in FORCE_NAMES], colors=list(_C_FORCES)),
            static=True,
        )
        rec.log(
            "plots/command",
            rr.SeriesLines(names=["u1 [m/s]", "u2 [rad/s]", "emergency"]),
            static=True,
        )
        self._statics_done = True

    def begin_episode(
        self,
        layout: LayoutLike,
        config: CarNavConfig,
        grid_spec: GridSpecLike | None = None,
        *,
        walls: bool | None = None,
        title: str = "",
    ) -> int:
        """Start an episode: log its world (obstacles, target, grid extent) at its first step.

        The first call also logs the layout-independent entities (static) and sends the
        default blueprint, framed on this episode's grid (or arena).

        Args:
            layout: The episode's :class:`carnav_env.scenarios.Layout`.
            config: The env's config (car size, lidar mount, grid window and crop).
            grid_spec: The global grid (``x_min, y_min, cell, nx, ny``), if any.
            walls: Whether the arena has boundary walls (default: ``layout.walls``).
            title: Free text shown in ``episode/info``.

        Returns:
            The episode index within this recording (0, 1, ...).
        """
        self._ensure_open()
        if not isinstance(config, CarNavConfig):
            raise TypeError(f"config must be a CarNavConfig, got {config!r}")
        self._send()
        rec = self.stream
        self._episode += 1
        self._step_offset = self._next_step
        self._time_offset = self._next_time + (config.dt if self._episode > 0 else 0.0)
        self._last_grid_step = None
        self._last_xy = None
        self._forces_seen = False
        first = not self._statics_done
        if first:
            self._log_statics(config)
        if walls is None:
            walls = bool(getattr(layout, "walls", False))

        circles = np.asarray(layout.circles, dtype=np.float64).reshape(-1, 3)
        x0, y0, x1, y1 = (float(b) for b in layout.bounds)
        if grid_spec is not None:
            gx0, gy0, c = float(grid_spec.x_min), float(grid_spec.y_min), float(grid_spec.cell)
            nx, ny = int(grid_spec.nx), int(grid_spec.ny)
            if not (c > 0 and nx >= 1 and ny >= 1):
                raise ValueError(f"grid_spec={grid_spec!r} needs cell > 0 and nx, ny >= 1")
            grid_box = (gx0, gy0, gx0 + nx * c, gy0 + ny * c)
        if first:
            pad = 0.05 * max(x1 - x0, y1 - y0)  # the arena, a little margin around it
            frame_bounds = (x0 - pad, y0 - pad, x1 + pad, y1 + pad)
            g = config.grid
            ox = 0.0 if g.placement == "centred" else 0.5 * g.local_length
            extent = max(ox + 0.5 * g.local_length, 0.5 * g.local_width)
            extent = max(extent, 0.5 * g.crop_size * g.cell) + 1.0
            rec.send_blueprint(
                make_blueprint(frame_bounds, local_extent=extent),
                make_active=True,
                make_default=True,
            )

        self._set_time(self._step_offset, self._time_offset)
        rec.log(
            "world/bounds",
            rr.LineStrips2D(
                [_closed([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])],
                radii=0.15 if walls else 0.03,
                colors=[_C_WALL],
                labels=["walls" if walls else "arena"],
            ),
        )
        rec.log(
            "world/obstacles/circles",
            rr.LineStrips2D(
                [_circle(cx, cy, r) for cx, cy, r in circles], colors=[_C_OBST], radii=0.05
            ),
        )
        rec.log(
            "world/obstacles/polygons",
            rr.LineStrips2D([_closed(p) for p in layout.polygons], colors=[_C_OBST], radii=0.05),
        )
        tx, ty = (float(t) for t in layout.target)
        rec.log(
            "world/target",
            rr.Points2D(
                [[tx, ty]], radii=config.goal_tolerance, colors=[_C_TARGET], labels=["target"]
            ),
        )
        sx, sy, sth = (float(s) for s in layout.start)
        rec.log("world/start", rr.Points2D([[sx, sy]], radii=0.15, colors=[_C_START]))
        if grid_spec is not None:
            rec.log(
                "world/grid",
                rr.Transform3D(translation=[gx0, gy0, 0.0], scale=[c, c, 1.0]),
            )
            fx0, fy0, fx1, fy1 = grid_box
            rec.log(
                "world/grid_extent",
                rr.LineStrips2D(
                    [_closed([[fx0, fy0], [fx1, fy0], [fx1, fy1], [fx0, fy1]])],
                    colors=[_C_EXTENT],
                    radii=0.05,
                    labels=[f"global grid {nx}×{ny} @ {c:g} m"],
                ),
            )
        text = (
            f"# episode {self._episode}\n\n{title}\n\n"
            f"* start (x, y, θ) = ({sx:.3f}, {sy:.3f}, {sth:.3f})\n"
            f"* target (x, y) = ({tx:.3f}, {ty:.3f})\n"
            f"* {len(circles)} discs, {len(layout.polygons)} polygons, walls: {walls}\n"
            f"* decision rate {config.decision_hz:g} Hz, lidar {config.lidar.n_beams} beams\n"
        )
        rec.log("episode/info", rr.TextDocument(text, media_type="text/markdown"))
        return self._episode

    def _set_time(self, step: int, sim_time: float) -> None:
        self.stream.set_time("step", sequence=step)
        self.stream.set_time("sim_time", duration=sim_time)

    # ------------------------------------------------------------------ steps
    def log_step(
        self,
        step: int,
        sim_time: float,
        pose: ArrayLike,
        *,
        estimated_pose: ArrayLike | None = None,
        steer: float | None = None,
        speed: float | None = None,
        distance_to_goal: float | None = None,
        reward: float | None = None,
        reward_terms: Mapping[str, float] | None = None,
        scan_points: ArrayLike | None = None,
        crop: ArrayLike | None = None,
        grid: ArrayLike | Callable[[], ArrayLike] | None = None,
        force_grid: bool = False,
    ) -> int:
        """Buffer one step of the current episode.

        Args:
            step: Step index within the episode (0 = the reset), strictly increasing.
            sim_time: Simulated time within the episode [s].
            pose: True car-centre pose (x, y, θ) [m, m, rad].
            estimated_pose: GNSS + IMU estimate (x, y, θ).
            steer: Steering angle φ [rad] (turns the drawn front wheels).
            speed: Front-axle speed u1 [m/s].
            distance_to_goal: [m].
            reward: Total reward of the step.
            reward_terms: Named reward terms; the names of the first call fix the series.
            scan_points: ``(K, 2)`` world points of the valid lidar returns [m].
            crop: The observation grid, ``(S, S)`` or ``(1, S, S)`` uint8.
            grid: The global probability of occurrence ``(ny, nx)`` in [0, 1] (row = iy),
                or a callable returning it; read only when the grid is due.
            force_grid: Log the grid now even if ``grid_every`` steps have not passed.

        Returns:
            The global ``step`` timeline value of this step.

        Raises:
            ValueError: on a non-increasing step, a non-finite pose or time, or arrays of
                the wrong shape.
            RuntimeError: before :meth:`begin_episode` or after :meth:`close`.
        """
        self._ensure_open()
        if self._episode < 0:
            raise RuntimeError("call begin_episode() before log_step()")
        if isinstance(step, bool) or not isinstance(step, (int, np.integer)) or step < 0:
            raise ValueError(f"step={step!r} must be an integer >= 0")
        g_step = self._step_offset + int(step)
        if g_step <= self._last_step:
            raise ValueError(
                f"step={step} is not after the last logged step "
                f"{self._last_step - self._step_offset} of this episode"
            )
        t = float(sim_time)
        if not (math.isfinite(t) and t >= 0):
            raise ValueError(f"sim_time={sim_time!r} must be finite and >= 0")
        g_time = self._time_offset + t
        if g_time < self._last_time:
            raise ValueError(f"sim_time={sim_time!r} goes backwards within the episode")
        row = self._state[self._n]
        row[:] = np.nan
        self._hits[self._n] = self._crops[self._n] = self._terms[self._n] = None
        row[_X : _TH + 1] = _pose3("pose", pose)
        if estimated_pose is not None:
            row[_EX : _ETH + 1] = _pose3("estimated_pose", estimated_pose)
        for col, name, value in (
            (_STEER, "steer", steer),
            (_SPEED, "speed", speed),
            (_DIST, "distance_to_goal", distance_to_goal),
            (_REWARD, "reward", reward),
        ):
            if value is not None:
                f = float(value)
                if not math.isfinite(f):
                    raise ValueError(f"{name}={value!r} must be finite")
                row[col] = f
        if scan_points is not None:
            pts = np.array(scan_points, dtype=np.float32)  # a copy: the caller may reuse it
            if pts.ndim != 2 or pts.shape[1] != 2 or not np.isfinite(pts).all():
                raise ValueError(
                    f"scan_points must be a finite (K, 2) array, got shape {pts.shape}"
                )
            self._hits[self._n] = pts
        if crop is not None:
            img = np.asarray(crop)
            if img.ndim == 3 and img.shape[0] == 1:
                img = img[0]
            if img.ndim != 2 or img.dtype != np.uint8:
                raise ValueError(
                    f"crop must be a uint8 (S, S) or (1, S, S) array, got "
                    f"{img.dtype} {np.shape(crop)}"
                )
            self._format_if_new("local/grid", img.shape, g_step, g_time)
            self._crops[self._n] = img.copy()
        if reward_terms is not None:
            try:
                self._terms[self._n] = {str(k): float(v) for k, v in reward_terms.items()}
            except (AttributeError, TypeError, ValueError):
                raise ValueError(
                    f"reward_terms must map names to numbers, got {reward_terms!r}"
                ) from None
        if self._n == 0:
            self._t_first = time.monotonic()
        self._steps[self._n] = g_step
        self._times[self._n] = g_time
        self._n += 1
        self._last_step = g_step
        self._last_time = g_time
        self._next_step = g_step + 1
        self._next_time = g_time
        self._n_steps += 1

        if grid is not None and (
            force_grid
            or self._last_grid_step is None
            or g_step - self._last_grid_step >= self.config.grid_every
        ):
            self._log_grid(g_step, g_time, grid() if callable(grid) else grid)

        if self._n >= self.config.batch_steps or (
            time.monotonic() - self._t_first >= self.config.flush_interval_s
        ):
            self._send()
        return g_step

    def _log_grid(self, g_step: int, g_time: float, grid: ArrayLike) -> None:
        """Buffer a uint8 copy of the global grid for the current (last) row."""
        p = np.asarray(grid)
        if p.ndim != 2:
            raise ValueError(f"grid must be a 2-D (ny, nx) probability array, got {p.shape}")
        if p.dtype == np.uint8:
            img = p.copy()
        else:
            img = np.empty(p.shape, dtype=np.uint8)
            np.rint(np.clip(p, 0.0, 1.0) * 255.0, out=img, casting="unsafe")
        self._format_if_new("world/grid", img.shape, g_step, g_time)
        self._grids.append((self._n - 1, img))
        self._last_grid_step = g_step

    def _format_if_new(self, path: str, shape: tuple[int, ...], g_step: int, g_time: float) -> None:
        """Log an image entity's format when its shape changes (rows then carry pixels only)."""
        if self._formats.get(path) == shape:
            return
        ny, nx = shape
        self._set_time(g_step, g_time)
        self.stream.log(
            path,
            rr.Image.from_fields(
                format=rr.components.ImageFormat(
                    width=nx, height=ny, color_model="L", channel_datatype="U8"
                )
            ),
        )
        self._formats[path] = shape

    def log_diagnostics(
        self, diagnostics: Mapping[str, Any] | None, step: int | None = None
    ) -> None:
        """Record a policy's ``last_diagnostics`` (see :mod:`controllers.base`) at a step.

        The forces are drawn in the estimated body frame of that step
        (``world/estimate/forces``, ``local/forces``) and their magnitudes and the commands
        go to ``plots/forces`` and ``plots/command``.

        Args:
            diagnostics: ``None`` (clears the arrows if any were shown) or the dict with
                ``frame == "body"``, ``points`` ``front``/``rear`` and ``forces``
                ``attractive``/``repulsive_front``/``repulsive_rear``/``total``, and optional
                ``u1``, ``u2``, ``emergency``.
            step: Step index within the episode the diagnostics describe (the observation
                the policy decided on); default: the last logged step.

        Raises:
            ValueError: on a malformed dict or a step that was never logged.
        """
        self._ensure_open()
        if self._last_step < self._step_offset and step is None:
            raise RuntimeError("log a step of this episode before its diagnostics")
        g_step = self._last_step if step is None else self._step_offset + int(step)
        if g_step > self._last_step or g_step < self._step_offset:
            raise ValueError(f"step={step!r} has not been logged in this episode")
        g_time = self._time_of(g_step)
        if diagnostics is None:
            if self._forces_seen:
                self._diag_rows.append((g_step, g_time, None))
            return
        self._diag_rows.append((g_step, g_time, _parse_diagnostics(diagnostics)))
        self._forces_seen = True

    def _time_of(self, g_step: int) -> float:
        hit = np.nonzero(self._steps[: self._n] == g_step)[0]
        if hit.size:
            return float(self._times[hit[0]])
        if g_step == self._last_step:
            return self._last_time
        raise ValueError(
            f"step {g_step - self._step_offset} was already sent; log diagnostics right after "
            "the step they describe"
        )

    # ------------------------------------------------------------------ sending
    @staticmethod
    def _index(steps: NDArray[np.int64], times: NDArray[np.float64]) -> list[rr.TimeColumn]:
        return [
            rr.TimeColumn("step", sequence=steps),
            rr.TimeColumn("sim_time", duration=times),
        ]

    def _send(self) -> None:
        """Hand every buffered row to the stream as columns, then empty the buffers."""
        n = self._n
        if n == 0 and not self._diag_rows:
            return
        rec = self.stream
        try:
            if n:
                self._send_steps(rec, n)
            if self._diag_rows:
                self._send_diagnostics(rec)
        finally:
            self._n = 0
            self._hits = [None] * self.config.batch_steps
            self._crops = [None] * self.config.batch_steps
            self._terms = [None] * self.config.batch_steps
            self._grids = []
            self._diag_rows = []

    def _send_steps(self, rec: rr.RecordingStream, n: int) -> None:
        steps, times, st = self._steps[:n].copy(), self._times[:n].copy(), self._state[:n]
        full = self._index(steps, times)

        def idx(rows: NDArray[np.bool_] | NDArray[np.int64]) -> list[rr.TimeColumn]:
            if rows.dtype == np.bool_ and rows.all():
                return full
            return self._index(steps[rows], times[rows])

        # true pose, front wheels, trajectory
        xy = st[:, [_X, _Y]]
        rec.send_columns(
            "world/car",
            indexes=full,
            columns=rr.Transform3D.columns(
                translation=np.column_stack([xy, np.zeros(n)]), quaternion=_quat_z(st[:, _TH])
            ),
        )
        steer = st[:, _STEER]
        has = np.isfinite(steer)
        if has.any() and self._wheels is not None:
            rec.send_columns(
                "world/car/front_wheels",
                indexes=idx(has),
                columns=rr.LineStrips2D.columns(strips=self._wheels.front(steer[has])).partition(
                    np.full(int(has.sum()), 2)
                ),
            )
        prev = np.vstack([xy[:1] if self._last_xy is None else self._last_xy[None], xy[:-1]])
        rec.send_columns(
            "world/trajectory",
            indexes=full,
            columns=rr.LineStrips2D.columns(strips=np.stack([prev, xy], axis=1).astype(np.float32)),
        )
        self._last_xy = xy[-1].copy()
        # estimated pose
        has_est = np.isfinite(st[:, _EX])
        est = st[:, [_EX, _EY, _ETH]]
        if has_est.any():
            e = est[has_est]
            rec.send_columns(
                "world/estimate",
                indexes=idx(has_est),
                columns=rr.Transform3D.columns(
                    translation=np.column_stack([e[:, :2], np.zeros(len(e))]),
                    quaternion=_quat_z(e[:, 2]),
                ),
            )
        # lidar hits, in the world and in the estimated body frame
        hits = self._hits[:n]
        rows = np.array([i for i in range(n) if hits[i] is not None], dtype=np.int64)
        if rows.size:
            pts = [hits[i] for i in rows]
            counts = np.array([len(p) for p in pts])
            allp = np.concatenate(pts)
            rec.send_columns(
                "world/lidar/hits",
                indexes=full if rows.size == n else idx(rows),
                columns=rr.Points2D.columns(positions=allp).partition(counts),
            )
            keep = has_est[rows]
            if self.config.local_hits and keep.any():
                li, cts = rows[keep], counts[keep]
                p = (allp if keep.all() else np.concatenate([hits[i] for i in li])).astype(
                    np.float64
                )
                pe = np.repeat(est[li], cts, axis=0)
                dx, dy = p[:, 0] - pe[:, 0], p[:, 1] - pe[:, 1]
                c, s = np.cos(pe[:, 2]), np.sin(pe[:, 2])
                body = np.column_stack([c * dx + s * dy, -s * dx + c * dy]).astype(np.float32)
                rec.send_columns(
                    "local/lidar/hits",
                    indexes=full if li.size == n else idx(li),
                    columns=rr.Points2D.columns(positions=body).partition(cts),
                )
        # images: observation crops and the global grid (their formats are logged apart)
        crops = self._crops[:n]
        rows = np.array([i for i in range(n) if crops[i] is not None], dtype=np.int64)
        if rows.size:
            rec.send_columns(
                "local/grid",
                indexes=full if rows.size == n else idx(rows),
                columns=rr.Image.columns(buffer=[crops[i].reshape(-1) for i in rows]),
            )
        if self._grids:
            rows = np.array([i for i, _ in self._grids], dtype=np.int64)
            rec.send_columns(
                "world/grid",
                indexes=idx(rows),
                columns=rr.Image.columns(buffer=[g.reshape(-1) for _, g in self._grids]),
            )
        # scalars
        for path, col in (
            ("plots/speed", _SPEED),
            ("plots/steer", _STEER),
            ("plots/distance_to_goal", _DIST),
        ):
            ok = np.isfinite(st[:, col])
            if ok.any():
                rec.send_columns(
                    path, indexes=idx(ok), columns=rr.Scalars.columns(scalars=st[ok, col])
                )
        self._send_rewards(rec, n, steps, times, st)

    def _send_rewards(
        self,
        rec: rr.RecordingStream,
        n: int,
        steps: NDArray[np.int64],
        times: NDArray[np.float64],
        st: NDArray[np.float64],
    ) -> None:
        terms = self._terms[:n]
        rows = [i for i in range(n) if terms[i] is not None or np.isfinite(st[i, _REWARD])]
        if not rows:
            return
        if self._reward_names is None:
            first = next((terms[i] for i in rows if terms[i] is not None), {})
            self._reward_names = tuple(sorted(first))
            rec.log(
                "plots/reward",
                rr.SeriesLines(names=[*self._reward_names, "total (weighted)"]),
                static=True,
            )
        names = self._reward_names
        k = len(names) + 1
        vals = np.full((len(rows), k), np.nan)
        for j, i in enumerate(rows):
            t = terms[i]
            if t is not None:
                vals[j, :-1] = [t.get(name, math.nan) for name in names]
            vals[j, -1] = st[i, _REWARD]
        r = np.array(rows)
        rec.send_columns(
            "plots/reward",
            indexes=self._index(steps[r], times[r]),
            columns=rr.Scalars.columns(scalars=vals.reshape(-1)).partition(np.full(len(rows), k)),
        )

    def _send_diagnostics(self, rec: rr.RecordingStream) -> None:
        rows = self._diag_rows
        steps = np.array([r[0] for r in rows], dtype=np.int64)
        times = np.array([r[1] for r in rows])
        idx = self._index(steps, times)
        counts = np.array([0 if r[2] is None else 4 for r in rows])
        reported = [r[2] for r in rows if r[2] is not None]
        d = np.stack(reported) if reported else np.zeros((0, 19))
        origins = d[:, :8].reshape(-1, 2)  # (4m, 2): per row the points of FORCE_NAMES
        forces = d[:, 8:16].reshape(-1, 2)
        mag = np.hypot(forces[:, 0], forces[:, 1])
        shown = np.minimum(mag * self.config.force_scale, self.config.max_arrow_length)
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
            fidx = idx if has.all() else self._index(steps[has], times[has])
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

    # ------------------------------------------------------------------ lifecycle
    def flush(self) -> None:
        """Send every buffered step and wait until the stream has written it."""
        self._ensure_open()
        self._send()
        self.stream.flush(timeout_sec=30.0)

    def close(self) -> None:
        """Flush, then disconnect the stream (completes the ``.rrd``); idempotent."""
        if self._closed:
            return
        self._closed = True
        atexit.unregister(self._hook)
        try:
            self._send()
        finally:
            try:
                self.stream.flush(timeout_sec=30.0)
            finally:
                self.stream.disconnect()

    def __enter__(self) -> EpisodeRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "closed" if self._closed else "open"
        return (
            f"EpisodeRecorder({self.path or self.stream.get_recording_id()!s}, {state}, "
            f"episodes={self._episode + 1}, steps={self._n_steps})"
        )


def _pose3(name: str, pose: ArrayLike) -> NDArray[np.float64]:
    p = np.asarray(pose, dtype=np.float64).reshape(-1)
    if p.shape[0] < 3 or not np.isfinite(p[:3]).all():
        raise ValueError(f"{name}={pose!r} must hold a finite (x, y, θ)")
    return p[:3]


def _parse_diagnostics(diag: Mapping[str, Any]) -> NDArray[np.float64]:
    """Flatten a diagnostics dict to origins (4×2), forces (4×2), u1, u2, emergency."""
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


# --------------------------------------------------------------------------- opening
def has_display() -> bool:
    """Whether a native viewer window can open here (always on macOS/Windows)."""
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def open_recorder(
    path: str | os.PathLike[str] | None,
    *,
    spawn: bool = False,
    application_id: str = "carnav",
    recording_id: str | None = None,
    config: RecorderConfig | None = None,
    port: int = 9876,
) -> EpisodeRecorder:
    """Open a recorder on a new explicit stream that saves to ``path`` and/or a viewer.

    Args:
        path: ``.rrd`` file to write (parent folders are created); ``None`` for viewer only.
        spawn: Also start a native rerun viewer and stream to it, when a display exists
            (:func:`has_display`); otherwise warn and only save.
        application_id: rerun application id (recordings of one id share blueprints).
        recording_id: rerun recording id (default: a random one).
        config: Logging cadence and drawing options.
        port: Viewer port for ``spawn``.

    Returns:
        The recorder; call :meth:`EpisodeRecorder.close` (or use ``with``) when done.

    Raises:
        ValueError: when there is nowhere to log (no path, and no viewer can be spawned).
    """
    sinks: list[Any] = []
    target: Path | None = None
    if path is not None:
        target = Path(path)
        if target.is_dir():
            raise ValueError(f"path={str(path)!r} is a directory; give a .rrd file name")
        target.parent.mkdir(parents=True, exist_ok=True)
        sinks.append(rr.FileSink(str(target)))
    spawn_viewer = False
    if spawn:
        if has_display():
            spawn_viewer = True
            sinks.append(rr.GrpcSink(url=f"rerun+http://127.0.0.1:{port}/proxy"))
        else:
            warnings.warn(
                "spawn=True but no display (DISPLAY/WAYLAND_DISPLAY unset): not starting a "
                "viewer" + (f"; the recording still goes to {target}" if target else ""),
                stacklevel=2,
            )
    if not sinks:
        raise ValueError("open_recorder needs a path, or spawn=True where a display exists")
    stream = rr.RecordingStream(application_id, recording_id=recording_id)
    stream.set_log_time_enabled(False)  # timelines: step and sim_time only
    if spawn_viewer:
        stream.spawn(port=port, connect=False)
    stream.set_sinks(*sinks)
    recorder = EpisodeRecorder(stream, config)
    recorder.path = target
    return recorder


# --------------------------------------------------------------------------- wrapper
class RecordEpisode(gym.Wrapper):
    """Record every episode of a CarNav env (possibly wrapped) into one rerun recording.

    Wrap the env returned by ``gymnasium.make`` (so the observation still has its
    ``grid``) and drive it as usual; the baseline controller and RL agents are then
    recorded identically. Each ``reset`` starts an episode in the recording; each
    ``step`` logs when its index is a multiple of ``record_every``, and the last step of
    an episode is always logged.

    Policy diagnostics (the ``last_diagnostics`` side channel of :mod:`controllers.base`)
    are attached to the step whose observation the policy decided on. Either pass
    ``diagnostics=lambda: policy.last_diagnostics`` (read at the start of each ``step``,
    i.e. right after ``predict``), or call :meth:`log_diagnostics` after ``predict`` and
    before ``step``.

    Example::

        env = RecordEpisode(gym.make("CarNav-v0", scenario="paper"), "paper.rrd",
                            diagnostics=lambda: policy.last_diagnostics)
        obs, info = env.reset(seed=0)
        done = False
        while not done:
            action, _ = policy.predict(obs, deterministic=True)
            obs, r, term, trunc, info = env.step(action)
            done = term or trunc
        env.close()                               # completes paper.rrd

    One recorder serves one env: give each env of a vector env its own path.

    Args:
        env: A CarNav env; ``env.unwrapped`` must have ``layout`` and ``config`` (and may
            have ``perception`` and ``last_scan_points``, logged when present).
        recorder: An :class:`EpisodeRecorder` (e.g. from :func:`open_recorder`) or a path
            to open one at (then ``spawn``, ``application_id``, ``recording_id`` and
            ``config`` apply).
        record_every: Log every Nth step (≥ 1).
        grid_every: Overrides ``config.grid_every`` of a recorder opened here.
        diagnostics: Optional callable returning the policy's current diagnostics or None.
        close_recorder: Close the recorder in :meth:`close` (default: always; pass False to
            keep recording other envs into it).
        spawn: See :func:`open_recorder`.
        application_id: See :func:`open_recorder`.
        recording_id: See :func:`open_recorder`.
        config: See :func:`open_recorder`.
    """

    def __init__(
        self,
        env: gym.Env,
        recorder: EpisodeRecorder | str | os.PathLike[str],
        *,
        record_every: int = 1,
        grid_every: int | None = None,
        diagnostics: Callable[[], Mapping[str, Any] | None] | None = None,
        close_recorder: bool = True,
        spawn: bool = False,
        application_id: str = "carnav",
        recording_id: str | None = None,
        config: RecorderConfig | None = None,
    ) -> None:
        super().__init__(env)
        if isinstance(record_every, bool) or not isinstance(record_every, int) or record_every < 1:
            raise ValueError(f"record_every={record_every!r} must be an integer >= 1")
        if diagnostics is not None and not callable(diagnostics):
            raise ValueError(f"diagnostics={diagnostics!r} must be a callable or None")
        base = env.unwrapped
        for attr in ("layout", "config"):
            if not hasattr(base, attr):
                raise TypeError(
                    f"RecordEpisode needs a CarNav env: {type(base).__name__} has no {attr!r}"
                )
        if isinstance(recorder, EpisodeRecorder):
            if config is not None or grid_every is not None:
                raise ValueError(
                    "config and grid_every apply only when RecordEpisode opens the recorder"
                )
            self.recorder = recorder
        else:
            cfg = config or RecorderConfig()
            if grid_every is not None:
                cfg = dataclasses.replace(cfg, grid_every=grid_every)
            self.recorder = open_recorder(
                recorder,
                spawn=spawn,
                application_id=application_id,
                recording_id=recording_id,
                config=cfg,
            )
        self.record_every = record_every
        self.diagnostics = diagnostics
        self.close_recorder = close_recorder
        self._step = -1  # env step index within the episode; -1 before reset
        self._logged_step = -1  # episode step index of the last logged step
        self._done = False

    def _safely(self, fn: Callable[[], Any]) -> Any:
        try:
            return fn()
        except BaseException:
            if not self.recorder.closed:
                try:
                    self.recorder.flush()
                except Exception:  # noqa: BLE001 - never mask the original error
                    pass
            raise

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> Any:
        """Reset the env and start an episode in the recording (logged as step 0)."""
        obs, info = self._safely(lambda: self.env.reset(seed=seed, options=options))
        base = self.env.unwrapped
        perception = getattr(base, "perception", None)
        spec = getattr(getattr(perception, "grid", None), "spec", None)
        title = f"scenario `{getattr(base, 'scenario_name', '?')}`, seed {seed}"
        self._safely(
            lambda: self.recorder.begin_episode(base.layout, base.config, spec, title=title)
        )
        self._step = 0
        self._logged_step = -1
        self._done = False
        self._safely(lambda: self._log(obs, None, info, final=False))
        return obs, info

    def step(self, action: Any) -> Any:
        """Step the env and log the step when it is due."""
        if self.diagnostics is not None:
            report = self.diagnostics
            self._safely(lambda: self.log_diagnostics(report()))
        obs, reward, terminated, truncated, info = self._safely(lambda: self.env.step(action))
        self._step += 1
        final = bool(terminated or truncated)
        if final or self._step % self.record_every == 0:
            self._safely(lambda: self._log(obs, float(reward), info, final=final))
        if final:
            self._done = True
            self._safely(self.recorder.flush)
        return obs, reward, terminated, truncated, info

    def log_diagnostics(self, diagnostics: Mapping[str, Any] | None) -> None:
        """Attach a policy's diagnostics to the current observation's step.

        Call it after ``predict`` and before ``step``. Dropped when the current step was
        not logged (``record_every``) or the episode is over.
        """
        if self._step < 0 or self._done or self._logged_step != self._step:
            return
        self.recorder.log_diagnostics(diagnostics, step=self._step)

    def _log(self, obs: Any, reward: float | None, info: Mapping[str, Any], final: bool) -> None:
        base = self.env.unwrapped
        perception = getattr(base, "perception", None)
        grid_obj = getattr(perception, "grid", None)
        crop = obs.get("grid") if isinstance(obs, Mapping) else None
        pose = info.get("pose")
        if pose is None:
            raise ValueError("RecordEpisode needs info['pose'] from the env")
        dt = getattr(base.config, "dt", 0.0)
        self.recorder.log_step(
            self._step,
            float(info.get("sim_time", self._step * dt)),
            pose,
            estimated_pose=info.get("estimated_pose"),
            steer=info.get("steer"),
            speed=info.get("speed"),
            distance_to_goal=info.get("distance_to_goal"),
            reward=reward,
            reward_terms=info.get("reward_terms") if reward is not None else None,
            scan_points=getattr(base, "last_scan_points", None),
            crop=crop,
            grid=grid_obj.probability if grid_obj is not None else None,
            force_grid=final,
        )
        self._logged_step = self._step

    def close(self) -> None:
        """Close the recorder (if owned, see ``close_recorder``) and the env."""
        try:
            if self.close_recorder:
                self.recorder.close()
        finally:
            super().close()
