"""Peer throughput: steps/s of ir-sim next to ``CarNav-v0``, measured in the same run.

The peer is `ir-sim <https://github.com/hanruihua/ir-sim>`_ (``pip install ir-sim``,
import name ``irsim``), a Python 2-D robot-navigation simulator built on shapely. Its
scenario is written at run time to a temporary YAML file (the text is in this module)
and is chosen to resemble ours: one Ackermann car (1.2 m × 0.8 m, wheelbase 0.8 m,
|v| ≤ 2 m/s, |steer| ≤ 0.61 rad) carrying a noise-free 2-D lidar of 181 beams over 180°
with an 80 m range, 12 static discs and 8 static boxes in a 50 m × 35 m world closed by
a wall (one closed line string), a goal 40 m ahead, ``step_time`` 0.05 s (our decision
period), headless (no figure, no window, no keyboard, no logging below ERROR).

Both sides are driven by uniform random commands (ours: normalised speed and steering
rate; ir-sim: speed and steering angle, its ``steer`` mode) and reset when an episode
ends (collision or goal) or after 1200 steps, CarNav's time limit. Timing starts after a
warm-up, and both figures are median block rates: ir-sim's over 5 equal blocks
(:func:`irsim_block_rates` gives them all, best included), ours as
:func:`benchmarks.speed.throughput.env_steps_per_second` reports it, in the same call.

What one step costs, and why the ratio favours neither side by construction but is not
like for like:

- ir-sim's ``env.step()``: one explicit Euler step of the kinematic model, a shapely
  transform of the robot's geometry, a rebuild of the scene's STRtree, the lidar (an
  STRtree query, then an analytic ray cast of the 181 beams against the boundary segments
  of every candidate, here all 21 obstacles since an 80 m scan covers the world), a
  batched collision test (STRtree query + ``shapely.intersects``) and the arrival test.
  No physics beyond "stop on overlap", no other sensors, no observation or reward. The
  lidar is most of the step, and the discs most of the lidar: ir-sim makes a circle a
  64-sided shapely polygon and tests every beam against every edge, so the 12 discs are
  ~770 of the ~800 edges (with boxes instead of discs it runs about 3× faster).
- ``CarNav-v0``'s ``env.step()`` through ``gym.make``: five RK4 substeps at 100 Hz with
  pymunk contact checks, the exact 181-beam ray cast, simulated GNSS and IMU, the
  occupancy-grid update from laser + estimated pose and its 64 × 64 egocentric crop, the
  state vector and reward terms, plus Gymnasium's wrappers. Our ``random`` scenario has
  fewer obstacles (about 7 plus 4 walls at the default difficulty) and is re-sampled on
  every reset, whereas ir-sim's reset restores the one fixed layout.

So ours does more per step, and ir-sim casts against more obstacles; the ratio says how
the two compare as RL environments at 181 beams, not which ray caster is faster.
"""

from __future__ import annotations

import contextlib
import gc
import io
import os
import statistics
import tempfile
import time
from types import ModuleType

import numpy as np

NOT_INSTALLED = "ir-sim not installed (pip install 'carnav[peers]')"
"""Name of the single row :func:`bench` returns when ``irsim`` cannot be imported."""

EPISODE_STEPS = 1200
"""Steps after which an ir-sim episode is reset, as CarNav-v0 truncates."""

_V_MAX = 2.0
_STEER_MAX = 0.61  # 35° [rad]

_WORLD_YAML = """\
world:
  width: 50
  height: 35
  step_time: 0.05
  collision_mode: stop
  control_mode: auto

robot:
  - name: car
    kinematics: {name: acker, mode: steer, wheelbase: 0.8}
    shape: {name: rectangle, length: 1.2, width: 0.8, wheelbase: 0.8}
    state: [5, 17.5, 0, 0]
    goal: [45, 17.5, 0]
    goal_threshold: 0.5
    vel_min: [-2.0, -0.61]
    vel_max: [2.0, 0.61]
    sensors:
      - {name: lidar2d, range_min: 0, range_max: 80, angle_range: 3.141592653589793,
         number: 181, noise: false}

obstacle:
  - {shape: {name: linestring, vertices: [[0, 0], [50, 0], [50, 35], [0, 35], [0, 0]]},
     state: [0, 0, 0], kinematics: {name: static}}
  - {shape: {name: circle, radius: 1.3}, state: [30.3, 29.0, 0], kinematics: {name: static}}
  - {shape: {name: circle, radius: 1.4}, state: [13.5, 11.7, 0], kinematics: {name: static}}
  - {shape: {name: circle, radius: 1.4}, state: [4.2, 26.8, 0], kinematics: {name: static}}
  - {shape: {name: circle, radius: 0.7}, state: [23.7, 11.8, 0], kinematics: {name: static}}
  - {shape: {name: circle, radius: 1.0}, state: [14.7, 15.9, 0], kinematics: {name: static}}
  - {shape: {name: circle, radius: 0.5}, state: [10.7, 20.8, 0], kinematics: {name: static}}
  - {shape: {name: circle, radius: 1.0}, state: [42.5, 21.2, 0], kinematics: {name: static}}
  - {shape: {name: circle, radius: 0.6}, state: [12.1, 23.1, 0], kinematics: {name: static}}
  - {shape: {name: circle, radius: 1.4}, state: [19.5, 3.1, 0], kinematics: {name: static}}
  - {shape: {name: circle, radius: 1.2}, state: [25.4, 27.6, 0], kinematics: {name: static}}
  - {shape: {name: circle, radius: 1.0}, state: [35.2, 5.7, 0], kinematics: {name: static}}
  - {shape: {name: circle, radius: 0.9}, state: [29.1, 4.7, 0], kinematics: {name: static}}
  - {shape: {name: rectangle, length: 2.6, width: 1.6}, state: [17.6, 7.4, 3.07],
     kinematics: {name: static}}
  - {shape: {name: rectangle, length: 2.2, width: 2.3}, state: [28.8, 20.5, 0.47],
     kinematics: {name: static}}
  - {shape: {name: rectangle, length: 2.9, width: 2.8}, state: [9.5, 27.5, 1.79],
     kinematics: {name: static}}
  - {shape: {name: rectangle, length: 2.7, width: 1.8}, state: [14.1, 4.1, 1.72],
     kinematics: {name: static}}
  - {shape: {name: rectangle, length: 0.9, width: 1.6}, state: [17.5, 24.8, 0.1],
     kinematics: {name: static}}
  - {shape: {name: rectangle, length: 2.1, width: 2.3}, state: [40.7, 13.0, 1.12],
     kinematics: {name: static}}
  - {shape: {name: rectangle, length: 1.2, width: 1.6}, state: [34.5, 9.6, 0.56],
     kinematics: {name: static}}
  - {shape: {name: rectangle, length: 2.1, width: 1.5}, state: [18.5, 30.5, 0.85],
     kinematics: {name: static}}
"""
"""The peer scenario: 1 Ackermann car with a 181-beam lidar, 1 wall, 12 discs, 8 boxes."""


def _import_irsim() -> ModuleType | None:
    """``irsim``, or ``None`` when it cannot be imported.

    Importing ``irsim`` tries the TkAgg and Qt5Agg matplotlib backends (printing a line
    for each that fails) before falling back to Agg; the prints are swallowed and the
    process's previous backend is put back, so this benchmark changes no plotting state.
    """
    import matplotlib

    backend = matplotlib.get_backend()
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            import irsim
    except ImportError:
        return None
    if matplotlib.get_backend().lower() != backend.lower():
        matplotlib.use(backend)
    return irsim


def irsim_block_rates(steps: int, blocks: int = 5, warmup: int = 50, seed: int = 0) -> list[float]:
    """Steps/s of each of ``blocks`` equal timed blocks of ``steps`` ir-sim steps in all.

    Random commands, reset on ``env.done()`` or after :data:`EPISODE_STEPS` steps;
    ``warmup`` untimed steps first. Raises ``ImportError`` if ``irsim`` is missing.
    """
    irsim = _import_irsim()
    if irsim is None:
        raise ImportError("irsim is not installed (pip install ir-sim)")
    if steps < 1 or blocks < 1:
        raise ValueError(f"need steps >= 1 and blocks >= 1, got {steps=}, {blocks=}")
    per_block = max(steps // blocks, 1)
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1.0, 1.0, (4096, 2, 1)) * np.array([[_V_MAX], [_STEER_MAX]])

    with tempfile.TemporaryDirectory(prefix="carnav-peers-") as tmp:
        path = os.path.join(tmp, "carnav_peer.yaml")
        with open(path, "w") as fh:
            fh.write(_WORLD_YAML)
        env = irsim.make(path, headless=True, log_level="ERROR", seed=seed)
    try:
        k = 0  # steps since the last reset
        i = 0

        def run(n: int) -> None:
            nonlocal k, i
            for _ in range(n):
                env.step(actions[i & 4095])
                i += 1
                k += 1
                if k >= EPISODE_STEPS or env.done():
                    env.reset()
                    k = 0

        run(warmup)
        rates = []
        for _ in range(blocks):
            gc.collect()
            t0 = time.perf_counter()
            run(per_block)
            rates.append(per_block / (time.perf_counter() - t0))
    finally:
        env.end(ending_time=0.0)
    return rates


def irsim_steps_per_second(steps: int) -> float:
    """Median-block steps/s of the ir-sim peer scenario over ``steps`` timed steps."""
    return statistics.median(irsim_block_rates(steps))


def _carnav_steps_per_second(steps: int) -> float:
    """CarNav-v0 steps/s at 181 beams (median block) from :mod:`benchmarks.speed.throughput`."""
    from benchmarks.speed.throughput import env_steps_per_second

    return env_steps_per_second(181, steps)[0]


def bench(quick: bool) -> list[tuple[str, float, str]]:
    """Rows for ``carnav bench``: ir-sim's steps/s and CarNav-v0's ratio to it."""
    if _import_irsim() is None:
        return [(NOT_INSTALLED, float("nan"), "")]
    peer = irsim_steps_per_second(1000 if quick else 6000)  # ~150-250 steps/s: keep it short
    ours = _carnav_steps_per_second(3000 if quick else 20_000)
    return [
        ("ir-sim steps/s, 181-beam lidar (median block)", peer, "1/s"),
        ("CarNav-v0 / ir-sim steps/s ratio", ours / peer, "x"),
    ]
