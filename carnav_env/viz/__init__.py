"""Episodes in rerun: a recorder on an explicit ``RecordingStream``, its blueprint and a wrapper.

Nothing here touches rerun's global stream: every call goes through the
``rerun.RecordingStream`` the recorder was given (STYLE §14). Rendering only
consumes state (STYLE §8): the recorder reads poses, scans and grids and never
feeds anything back into the env. ``import carnav_env`` does not import this package
(nor rerun); import it where a recording is made.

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
``local/grid``                        [S] transform ``translation=(−S/2·cell, −S/2·cell)``,
                                      ``scale=cell``; [T] ``Image`` of the observation crop
                                      (1, S, S); cell (r, c) centred at
                                      x_b = (c + ½ − S/2)·cell, y_b = (r + ½ − S/2)·cell
                                      (see :mod:`carnav_env.observation`)
``local/car``, ``local/window``       [S] footprint and local grid window in the body frame
``local/lidar/hits``                  [T] the same hits in the estimated body frame
``local/forces``                      [D] the same arrows as ``world/estimate/forces``
``plots/speed``, ``plots/steer``      [T] u1 [m/s], φ [rad] (each ``plots/`` entity names
                                      its series once, [S])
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

**Modules.** One job each:

* :mod:`~carnav_env.viz.recorder`: :class:`EpisodeRecorder` (timelines, episodes, when to
  send, the stream's lifecycle), :class:`RecorderConfig`, :func:`open_recorder`,
  :func:`has_display`;
* :mod:`~carnav_env.viz.scene`: the entities logged once per recording ([S]) and once per
  episode ([E]);
* :mod:`~carnav_env.viz.columns`: the per-step buffers ([T], [G]) and their
  ``send_columns``;
* :mod:`~carnav_env.viz.diagnostics`: the policy's diagnostics ([D]), :data:`FORCE_NAMES`;
* :mod:`~carnav_env.viz.blueprint`: the default layout, :func:`make_blueprint`;
* :mod:`~carnav_env.viz.wrapper`: the Gymnasium wrapper :class:`RecordEpisode`;
* :mod:`~carnav_env.viz.shapes`: outlines, quaternions and the wheel model they draw with.
"""

from carnav_env.viz.blueprint import make_blueprint
from carnav_env.viz.diagnostics import FORCE_NAMES, FORCE_POINTS
from carnav_env.viz.recorder import EpisodeRecorder, RecorderConfig, has_display, open_recorder
from carnav_env.viz.scene import GridSpecLike, LayoutLike
from carnav_env.viz.wrapper import RecordEpisode

__all__ = [
    "FORCE_NAMES",
    "FORCE_POINTS",
    "EpisodeRecorder",
    "GridSpecLike",
    "LayoutLike",
    "RecordEpisode",
    "RecorderConfig",
    "has_display",
    "make_blueprint",
    "open_recorder",
]
