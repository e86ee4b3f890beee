"""The episode recorder: timelines, episodes and the lifecycle of one explicit stream.

:class:`EpisodeRecorder` checks what it is given, keeps the ``step`` and ``sim_time``
timelines of consecutive episodes, decides when the pending steps are sent, and owns its
``rerun.RecordingStream`` (flush and disconnect on close, at interpreter exit too).
What is logged lives beside it: :mod:`carnav_env.viz.scene` (static and per-episode
entities), :mod:`carnav_env.viz.columns` (per-step rows),
:mod:`carnav_env.viz.diagnostics` (the policy's forces) and
:mod:`carnav_env.viz.blueprint` (the layout). :func:`open_recorder` makes one on a new
stream that saves to a file and/or a viewer.
"""

from __future__ import annotations

import atexit
import functools
import math
import os
import sys
import warnings
import weakref
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr
from numpy.typing import ArrayLike

from carnav_env.config import CarNavConfig
from carnav_env.validate import invalid
from carnav_env.viz.blueprint import framed_blueprint
from carnav_env.viz.columns import StepColumns, set_time
from carnav_env.viz.diagnostics import DiagnosticsColumns
from carnav_env.viz.scene import GridSpecLike, LayoutLike, episode_entities, static_entities
from carnav_env.viz.shapes import WheelModel

__all__ = ["EpisodeRecorder", "RecorderConfig", "has_display", "open_recorder"]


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


def _close_at_exit(ref: weakref.ReferenceType[EpisodeRecorder]) -> None:
    recorder = ref()
    if recorder is not None:
        recorder.close()


class EpisodeRecorder:
    """Logs CarNav episodes to an explicit ``rerun.RecordingStream`` (never the global one).

    Feed it explicit arrays: :meth:`begin_episode` once per episode, then
    :meth:`log_step` for each step to record (strictly increasing ``step``) and, when a
    policy reports them, :meth:`log_diagnostics`. :class:`carnav_env.viz.RecordEpisode`
    does all of this for a Gymnasium env; the hardware adapter can call it directly.

    The recorder owns its stream: :meth:`close` (also on ``with`` exit and at interpreter
    exit) flushes, then disconnects it, which completes the ``.rrd`` file. See
    :mod:`carnav_env.viz` for the entity tree, the timelines and the crash guarantees.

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
        self._wheels: WheelModel | None = None  # the car drawn by the static entities
        self._n_steps = 0
        self._steps = StepColumns(stream, config.batch_steps, local_hits=config.local_hits)
        self._diagnostics = DiagnosticsColumns(
            stream, force_scale=config.force_scale, max_arrow_length=config.max_arrow_length
        )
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

    # ------------------------------------------------------------------ episode
    def _ensure_open(self) -> None:
        if self._closed:
            raise RuntimeError("this EpisodeRecorder is closed; open a new one")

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
        default blueprint, framed on this episode's arena.

        Args:
            layout: The episode's :class:`carnav_env.scenarios.Layout`.
            config: The env's config (car size, lidar mount, grid window and crop).
            grid_spec: The global grid (``x_min, y_min, cell, nx, ny``), if any.
            walls: Whether the arena has boundary walls (default: ``layout.walls``).
            title: Free text shown in ``episode/info``.

        Returns:
            The episode index within this recording (0, 1, ...).

        Raises:
            TypeError: when ``config`` is not a :class:`carnav_env.config.CarNavConfig`.
            ValueError: on a grid spec without cells (nothing is logged then).
        """
        self._ensure_open()
        if not isinstance(config, CarNavConfig):
            raise TypeError(f"config must be a CarNavConfig, got {config!r}")
        if walls is None:
            walls = bool(getattr(layout, "walls", False))
        world = episode_entities(
            self._episode + 1, layout, config, grid_spec, walls=walls, title=title
        )
        self._send()
        rec = self.stream
        self._episode += 1
        self._step_offset = self._next_step
        self._time_offset = self._next_time + (config.dt if self._episode > 0 else 0.0)
        self._last_grid_step = None
        if self._wheels is None:  # the first episode of the recording
            self._wheels = WheelModel(config)
            for path, entity in static_entities(
                config, self._wheels, hit_radius=self.config.hit_radius
            ):
                rec.log(path, entity, static=True)
            x0, y0, x1, y1 = (float(b) for b in layout.bounds)
            rec.send_blueprint(
                framed_blueprint((x0, y0, x1, y1), config.grid),
                make_active=True,
                make_default=True,
            )
        self._steps.begin_episode(self._wheels)
        self._diagnostics.begin_episode()
        set_time(rec, self._step_offset, self._time_offset)
        for path, entity in world:
            rec.log(path, entity)
        return self._episode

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
        self._steps.append(
            g_step,
            g_time,
            pose,
            estimated_pose=estimated_pose,
            steer=steer,
            speed=speed,
            distance_to_goal=distance_to_goal,
            reward=reward,
            reward_terms=reward_terms,
            scan_points=scan_points,
            crop=crop,
        )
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
            self._steps.add_grid(grid() if callable(grid) else grid)
            self._last_grid_step = g_step

        if self._steps.full or self._steps.age() >= self.config.flush_interval_s:
            self._send()
        return g_step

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
        g_time = self._steps.time_of(g_step)
        if g_time is None:
            if g_step != self._last_step:
                raise ValueError(
                    f"step {g_step - self._step_offset} was already sent; log diagnostics "
                    "right after the step they describe"
                )
            g_time = self._last_time
        self._diagnostics.add(g_step, g_time, diagnostics)

    # ------------------------------------------------------------------ lifecycle
    def _send(self) -> None:
        """Hand every buffered row to the stream as columns, then empty the buffers."""
        if not self._steps and not self._diagnostics:
            return
        try:
            self._steps.send()
            self._diagnostics.send()
        finally:
            self._steps.clear()
            self._diagnostics.clear()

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
