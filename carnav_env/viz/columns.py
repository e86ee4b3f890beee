"""The pending steps of a recording, handed to rerun as columns (``send_columns``).

:class:`StepColumns` holds up to ``capacity`` logged steps in preallocated arrays (one row
per step: poses, steering, speed, distance, reward) and lists (lidar hits, observation
crops, reward terms, global grids), and :meth:`StepColumns.send` turns them into one
``send_columns`` call per entity. Each entity gets only the rows that carry its value, so
a value left out of a step leaves that entity untouched at that step.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping

import numpy as np
import rerun as rr
from numpy.typing import ArrayLike, NDArray

from carnav_env.viz.shapes import WheelModel, quat_z

__all__ = ["StepColumns", "set_time", "time_index"]

# columns of the per-step state buffer
_X, _Y, _TH, _EX, _EY, _ETH, _STEER, _SPEED, _DIST, _REWARD = range(10)
_NSTATE = 10


def set_time(stream: rr.RecordingStream, step: int, sim_time: float) -> None:
    """Set the stream's ``step`` (sequence) and ``sim_time`` (duration [s]) timelines."""
    stream.set_time("step", sequence=step)
    stream.set_time("sim_time", duration=sim_time)


def time_index(steps: NDArray[np.int64], times: NDArray[np.float64]) -> list[rr.TimeColumn]:
    """The ``step`` and ``sim_time`` index columns of ``send_columns`` rows."""
    return [
        rr.TimeColumn("step", sequence=steps),
        rr.TimeColumn("sim_time", duration=times),
    ]


def _pose3(name: str, pose: ArrayLike) -> NDArray[np.float64]:
    p = np.asarray(pose, dtype=np.float64).reshape(-1)
    if p.shape[0] < 3 or not np.isfinite(p[:3]).all():
        raise ValueError(f"{name}={pose!r} must hold a finite (x, y, θ)")
    return p[:3]


class StepColumns:
    """Buffers of the steps not yet sent, one row per step, in timeline order.

    The owner (:class:`carnav_env.viz.EpisodeRecorder`) checks the timelines and decides
    when to :meth:`send`; this class validates and copies the values, and knows how each
    entity is drawn from them: the car pose, its front wheels and trajectory segment
    (``world/car``, ``world/car/front_wheels``, ``world/trajectory``), the estimate
    (``world/estimate``), the lidar hits in the world and the estimated body frame, the
    observation crop (``local/grid``), the global grid (``world/grid``) and the scalar
    plots (``plots/speed``, ``plots/steer``, ``plots/distance_to_goal``,
    ``plots/reward``). Image formats are logged when an image's shape changes, at that
    step, so the rows carry pixels only.

    Args:
        stream: The stream the columns go to.
        capacity: Most rows held; the owner sends before it is exceeded (:attr:`full`).
        local_hits: Also send the hits in the estimated body frame (``local/lidar/hits``).
    """

    def __init__(self, stream: rr.RecordingStream, capacity: int, *, local_hits: bool) -> None:
        self.stream = stream
        self.capacity = int(capacity)
        self.local_hits = local_hits
        self.wheels: WheelModel | None = None
        self._last_xy: NDArray[np.float64] | None = None
        self._reward_names: tuple[str, ...] | None = None
        self._formats: dict[str, tuple[int, ...]] = {}
        self._steps = np.zeros(self.capacity, dtype=np.int64)
        self._times = np.zeros(self.capacity, dtype=np.float64)
        self._state = np.full((self.capacity, _NSTATE), np.nan)
        self._t_first = 0.0
        self.clear()

    def clear(self) -> None:
        """Drop every pending row (after :meth:`send`)."""
        n = self.capacity
        self._n = 0
        self._hits: list[NDArray[np.float32] | None] = [None] * n
        self._crops: list[NDArray[np.uint8] | None] = [None] * n
        self._terms: list[Mapping[str, float] | None] = [None] * n
        self._grids: list[tuple[int, NDArray[np.uint8]]] = []

    def begin_episode(self, wheels: WheelModel) -> None:
        """Start a new episode: its first trajectory segment starts at its first pose."""
        self.wheels = wheels
        self._last_xy = None

    def __len__(self) -> int:
        return self._n

    @property
    def full(self) -> bool:
        """Whether :attr:`capacity` rows are pending."""
        return self._n >= self.capacity

    def age(self) -> float:
        """Wall seconds since the oldest pending row was added."""
        return time.monotonic() - self._t_first

    def time_of(self, g_step: int) -> float | None:
        """``sim_time`` of the pending row at ``g_step``, or ``None`` if none is pending."""
        hit = np.nonzero(self._steps[: self._n] == g_step)[0]
        return float(self._times[hit[0]]) if hit.size else None

    # ------------------------------------------------------------------ adding
    def append(
        self,
        g_step: int,
        g_time: float,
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
    ) -> None:
        """Validate and buffer one step at timeline values ``g_step``, ``g_time``.

        The arguments are those of :meth:`carnav_env.viz.EpisodeRecorder.log_step`.
        Arrays are copied: the caller may reuse its buffers.

        Raises:
            ValueError: on a non-finite pose or value, or arrays of the wrong shape or type
                (then no row is added).
        """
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

    def add_grid(self, grid: ArrayLike) -> None:
        """Buffer a uint8 copy (round(255·P)) of the global grid for the last added row.

        Raises:
            ValueError: when ``grid`` is not a 2-D ``(ny, nx)`` array.
        """
        p = np.asarray(grid)
        if p.ndim != 2:
            raise ValueError(f"grid must be a 2-D (ny, nx) probability array, got {p.shape}")
        if p.dtype == np.uint8:
            img = p.copy()
        else:
            img = np.empty(p.shape, dtype=np.uint8)
            np.rint(np.clip(p, 0.0, 1.0) * 255.0, out=img, casting="unsafe")
        last = self._n - 1
        self._format_if_new(
            "world/grid", img.shape, int(self._steps[last]), float(self._times[last])
        )
        self._grids.append((last, img))

    def _format_if_new(self, path: str, shape: tuple[int, ...], g_step: int, g_time: float) -> None:
        """Log an image entity's format when its shape changes (rows then carry pixels only)."""
        if self._formats.get(path) == shape:
            return
        ny, nx = shape
        set_time(self.stream, g_step, g_time)
        self.stream.log(
            path,
            rr.Image.from_fields(
                format=rr.components.ImageFormat(
                    width=nx, height=ny, color_model="L", channel_datatype="U8"
                )
            ),
        )
        self._formats[path] = shape

    # ------------------------------------------------------------------ sending
    def send(self) -> None:
        """Hand every pending row to the stream as columns (the buffers stay: :meth:`clear`)."""
        n = self._n
        if n == 0:
            return
        rec = self.stream
        steps, times, st = self._steps[:n].copy(), self._times[:n].copy(), self._state[:n]
        full = time_index(steps, times)

        def idx(rows: NDArray[np.bool_] | NDArray[np.int64]) -> list[rr.TimeColumn]:
            if rows.dtype == np.bool_ and rows.all():
                return full
            return time_index(steps[rows], times[rows])

        # true pose, front wheels, trajectory
        xy = st[:, [_X, _Y]]
        rec.send_columns(
            "world/car",
            indexes=full,
            columns=rr.Transform3D.columns(
                translation=np.column_stack([xy, np.zeros(n)]), quaternion=quat_z(st[:, _TH])
            ),
        )
        steer = st[:, _STEER]
        has = np.isfinite(steer)
        if has.any() and self.wheels is not None:
            rec.send_columns(
                "world/car/front_wheels",
                indexes=idx(has),
                columns=rr.LineStrips2D.columns(strips=self.wheels.front(steer[has])).partition(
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
                    quaternion=quat_z(e[:, 2]),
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
            if self.local_hits and keep.any():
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
        self._send_rewards(n, steps, times, st)

    def _send_rewards(
        self,
        n: int,
        steps: NDArray[np.int64],
        times: NDArray[np.float64],
        st: NDArray[np.float64],
    ) -> None:
        """``plots/reward``: the named terms (series fixed by the first terms) and the total."""
        terms = self._terms[:n]
        rows = [i for i in range(n) if terms[i] is not None or np.isfinite(st[i, _REWARD])]
        if not rows:
            return
        if self._reward_names is None:
            first = next((terms[i] for i in rows if terms[i] is not None), {})
            self._reward_names = tuple(sorted(first))
            self.stream.log(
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
        self.stream.send_columns(
            "plots/reward",
            indexes=time_index(steps[r], times[r]),
            columns=rr.Scalars.columns(scalars=vals.reshape(-1)).partition(np.full(len(rows), k)),
        )
