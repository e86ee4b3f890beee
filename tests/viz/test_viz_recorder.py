"""Tests of carnav_env.viz.recorder (with the scene and the step columns it logs): the
recordings are read back with rerun's own RrdReader."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import textwrap
from types import SimpleNamespace

import numpy as np
import pytest
import rerun as rr
from viz_fixtures import CFG, LAYOUT, REPO, SPEC, Recording, angle_of, diag, synthetic_poses, wrap

from carnav_env.geometry import world_to_body
from carnav_env.scenarios import Layout
from carnav_env.viz import EpisodeRecorder, RecorderConfig, has_display, open_recorder
from carnav_env.viz import columns as viz_columns


# ----------------------------------------------------------------------------- config
@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("grid_every", 0),
        ("grid_every", 2.5),
        ("batch_steps", 0),
        ("batch_steps", True),
        ("flush_interval_s", 0.0),
        ("flush_interval_s", math.inf),
        ("force_scale", -1.0),
        ("max_arrow_length", math.nan),
        ("hit_radius", 0),
        ("local_hits", 1),
    ],
)
def test_recorder_config_names_the_bad_field(field, value):
    with pytest.raises(ValueError, match=f"RecorderConfig.{field}="):
        RecorderConfig(**{field: value})


# ----------------------------------------------------------------------------- synthetic
def test_synthetic_episode_round_trip(tmp_path):
    path = tmp_path / "ep.rrd"
    n = 70  # three batches of 32: checks continuity across sends
    poses = synthetic_poses(n)
    steers = [0.3 * math.sin(k / 7) for k in range(n)]
    cfg = RecorderConfig(batch_steps=32)
    with open_recorder(path, recording_id="synthetic-1", config=cfg) as rec:
        rec.begin_episode(LAYOUT, CFG, SPEC, title="synthetic")
        for k, pose in enumerate(poses):
            rec.log_step(
                k,
                k * CFG.dt,
                pose,
                estimated_pose=(pose[0] + 0.1, pose[1], pose[2]),
                steer=steers[k],
                speed=1.5,
                distance_to_goal=40.0 - k,
            )
    r = Recording(path)
    assert [(s.application_id, s.recording_id) for s in r.recordings] == [("carnav", "synthetic-1")]
    assert [b.application_id for b in r.blueprints] == ["carnav"]
    for entity in (
        "/world",
        "/world/bounds",
        "/world/obstacles/circles",
        "/world/obstacles/polygons",
        "/world/target",
        "/world/grid",
        "/world/grid_extent",
        "/world/car",
        "/world/car/footprint",
        "/world/car/front_wheels",
        "/world/estimate",
        "/world/estimate/local_window",
        "/world/trajectory",
        "/local",
        "/local/window",
        "/plots/speed",
        "/plots/steer",
        "/plots/distance_to_goal",
        "/episode/info",
    ):
        assert entity in r.entities(), entity
    # the y-up trick and the frames of the static parts
    assert r.static["/world"]["Transform3D:scale"] == [[1.0, -1.0, 1.0]]
    assert r.static["/local"]["Transform3D:scale"] == [[1.0, -1.0, 1.0]]
    body = np.array(r.static["/world/car/footprint"]["LineStrips2D:strips"][0])
    assert np.allclose(np.abs(body), [0.6, 0.4])  # 1.2 m × 0.8 m rectangle about the centre
    window = np.array(r.static["/world/estimate/local_window"]["LineStrips2D:strips"][0])
    assert np.allclose(window.min(0), [-15, -15]) and np.allclose(window.max(0), [15, 15])

    steps, times, trans = r.column("/world/car", "Transform3D:translation")
    assert steps == list(range(n))
    assert np.allclose(times, np.arange(n) * CFG.dt, atol=1e-9)
    assert np.allclose(np.array(trans)[:, 0, :2], np.array(poses)[:, :2], atol=1e-5)
    _, _, quats = r.column("/world/car", "Transform3D:quaternion")
    assert all(abs(wrap(angle_of(q[0]) - p[2])) < 1e-6 for q, p in zip(quats, poses, strict=True))
    _, _, est = r.column("/world/estimate", "Transform3D:translation")
    assert np.allclose(np.array(est)[:, 0, 0], np.array(poses)[:, 0] + 0.1, atol=1e-5)
    # trajectory: one segment per step from the previous pose (the first is degenerate)
    _, _, segs = r.column("/world/trajectory", "LineStrips2D:strips")
    segs = np.array([s[0] for s in segs])
    xy = np.array(poses)[:, :2]
    assert np.allclose(segs[0], [xy[0], xy[0]], atol=1e-5)
    assert np.allclose(segs[1:, 0], xy[:-1], atol=1e-5)  # across the batch boundaries
    assert np.allclose(segs[1:, 1], xy[1:], atol=1e-5)
    # front wheels: two rectangles at x = ℓ/2, long side turned by the steering angle
    _, _, wheels = r.column("/world/car/front_wheels", "LineStrips2D:strips")
    for k in (0, 17, 69):
        left = np.array(wheels[k][0])
        assert np.allclose(left[:4].mean(0), [0.4, CFG.vehicle.width / 2 - 0.048], atol=1e-5)
        edge = left[0] - left[1]  # (+l/2, +w/2) → (−l/2, +w/2): along the wheel
        assert abs(wrap(math.atan2(edge[1], edge[0]) - steers[k])) < 1e-5
    _, _, speed = r.column("/plots/speed", "Scalars:scalars")
    _, _, dist = r.column("/plots/distance_to_goal", "Scalars:scalars")
    assert speed == [[1.5]] * n and [d[0] for d in dist] == [40.0 - k for k in range(n)]
    # the static world of the episode is logged once, at its first step
    assert r.column("/world/obstacles/circles", "LineStrips2D:strips")[0] == [0]
    strips = r.column("/world/obstacles/circles", "LineStrips2D:strips")[2][0]
    for strip, (cx, cy, rad) in zip(strips, LAYOUT.circles, strict=True):
        d = np.hypot(np.array(strip)[:, 0] - cx, np.array(strip)[:, 1] - cy)
        assert np.allclose(d, rad, atol=1e-5)
    assert r.column("/world/target", "Points2D:radii")[2] == [[CFG.goal_tolerance]]
    # the recording never used rerun's global stream
    assert rr.get_global_data_recording() is None
    assert rr.get_thread_local_data_recording() is None


def test_global_grid_image_is_placed_in_world_coordinates(tmp_path):
    """docs/ALGORITHMS.md §2.1: cell (i, j) has its centre at (x_min + (i+½)c, y_min + (j+½)c)."""
    path = tmp_path / "grid.rrd"
    prob = np.zeros((SPEC.ny, SPEC.nx), dtype=np.float32)
    prob[7, 50] = 1.0  # row = iy = 7, col = ix = 50
    prob[0, 0] = 0.4
    with open_recorder(path) as rec:
        rec.begin_episode(LAYOUT, CFG, SPEC)
        rec.log_step(0, 0.0, (0.0, 0.0, 0.0), grid=prob)
    r = Recording(path)
    _, _, trans = r.column("/world/grid", "Transform3D:translation")
    _, _, scale = r.column("/world/grid", "Transform3D:scale")
    _, _, fmt = r.column("/world/grid", "Image:format")
    _, _, buf = r.column("/world/grid", "Image:buffer")
    assert fmt[0][0]["width"] == 80 and fmt[0][0]["height"] == 60
    img = np.array(buf[0][0], dtype=np.uint8).reshape(60, 80)
    assert img[7, 50] == 255 and img[0, 0] == round(0.4 * 255) and img.sum() == 255 + 102
    (tx, ty, _), (sx, sy, _) = trans[0][0], scale[0][0]
    iy, ix = np.argwhere(img == 255)[0]
    # pixel (row iy, col ix) spans [ix, ix+1] × [iy, iy+1] image units before the transform
    centre = (tx + (ix + 0.5) * sx, ty + (iy + 0.5) * sy)
    assert centre == pytest.approx((-15.0 + 50.5 * 0.5, -10.0 + 7.5 * 0.5))  # (10.25, -6.25)
    extent = np.array(r.column("/world/grid_extent", "LineStrips2D:strips")[2][0][0])
    assert np.allclose(extent.min(0), [-15, -10]) and np.allclose(extent.max(0), [25, 20])


def test_grid_is_read_lazily_every_grid_every_steps(tmp_path):
    path = tmp_path / "cadence.rrd"
    calls = []

    def grid():
        calls.append(1)
        return np.full((SPEC.ny, SPEC.nx), len(calls) / 10, dtype=np.float32)

    with open_recorder(path, config=RecorderConfig(grid_every=10)) as rec:
        rec.begin_episode(LAYOUT, CFG, SPEC)
        for k in range(35):
            rec.log_step(k, k * CFG.dt, (0.0, 0.0, 0.0), grid=grid, force_grid=k == 34)
    assert len(calls) == 5
    steps, _, buf = Recording(path).column("/world/grid", "Image:buffer")
    assert steps == [0, 10, 20, 30, 34]
    assert [b[0][0] for b in buf] == [round(255 * i / 10) for i in range(1, 6)]


def test_hits_and_crop_in_world_and_body_frames(tmp_path):
    path = tmp_path / "hits.rrd"
    rng = np.random.default_rng(3)
    est = (1.0, 2.0, math.pi / 2)
    hits0 = np.array([[1.0, 5.0], [0.0, 2.0]])  # body frame of est: (3, 0) and (0, 1)
    hits1 = rng.uniform(-20, 20, (181, 2))
    est1 = (-3.0, 4.0, -2.5)
    crop = rng.integers(0, 256, (1, 64, 64), dtype=np.uint8)
    with open_recorder(path) as rec:
        rec.begin_episode(LAYOUT, CFG, SPEC)
        rec.log_step(0, 0.0, (0, 0, 0), estimated_pose=est, scan_points=hits0, crop=crop)
        hits0[:] = 99.0  # the caller reuses its buffer: the recorder kept a copy
        rec.log_step(1, 0.05, (0, 0, 0), estimated_pose=est1, scan_points=hits1)
        rec.log_step(2, 0.1, (0, 0, 0), scan_points=np.zeros((0, 2)))
    r = Recording(path)
    steps, _, world = r.column("/world/lidar/hits", "Points2D:positions")
    assert steps == [0, 1, 2]
    assert np.allclose(world[0], [[1, 5], [0, 2]]) and world[2] == []
    assert np.allclose(world[1], hits1, atol=1e-5)
    steps, _, local = r.column("/local/lidar/hits", "Points2D:positions")
    assert steps == [0, 1]  # no estimate at step 2: nothing in the body frame
    assert np.allclose(local[0], [[3.0, 0.0], [0.0, 1.0]], atol=1e-6)
    assert np.allclose(local[1], world_to_body(est1, hits1.astype(np.float32)), atol=1e-4)
    steps, _, buf = r.column("/local/grid", "Image:buffer")
    assert steps == [0]
    assert np.array_equal(np.array(buf[0][0], dtype=np.uint8).reshape(64, 64), crop[0])
    _, _, fmt = r.column("/local/grid", "Image:format")
    assert (fmt[0][0]["width"], fmt[0][0]["height"]) == (64, 64)
    # crop cell (r, c) centre at ((c + ½ − S/2)·cell, (r + ½ − S/2)·cell): the transform
    (tx, ty, _), (sx, sy, _) = (
        r.static["/local/grid"]["Transform3D:translation"][0],
        r.static["/local/grid"]["Transform3D:scale"][0],
    )
    assert (tx + 0.5 * sx, ty + 63.5 * sy) == pytest.approx((-15.75, 15.75))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"step": 0}, "not after the last logged step"),
        ({"step": -1}, "step=-1"),
        ({"step": 2.0}, "step=2.0"),
        ({"sim_time": math.nan}, "sim_time=nan"),
        ({"pose": (0.0, math.inf, 0.0)}, "pose="),
        ({"pose": (1.0, 2.0)}, "pose="),
        ({"estimated_pose": (math.nan, 0, 0)}, "estimated_pose="),
        ({"speed": math.nan}, "speed=nan"),
        ({"scan_points": np.zeros((5, 3))}, r"scan_points .*\(5, 3\)"),
        ({"scan_points": np.full((2, 2), math.nan)}, "finite"),
        ({"crop": np.zeros((1, 8, 8), np.float32)}, "crop must be a uint8"),
        ({"grid": np.zeros(5)}, "2-D"),
        ({"reward_terms": [1.0]}, "reward_terms"),
        ({"reward_terms": {"goal": "yes"}}, "reward_terms"),
    ],
)
def test_log_step_rejects_bad_input(tmp_path, kwargs, match):
    with open_recorder(tmp_path / "bad.rrd") as rec:
        rec.begin_episode(LAYOUT, CFG, SPEC)
        rec.log_step(0, 0.0, (0, 0, 0))
        args = {"step": 1, "sim_time": 0.05, "pose": (0.0, 0.0, 0.0), **kwargs}
        with pytest.raises(ValueError, match=match):
            rec.log_step(args.pop("step"), args.pop("sim_time"), args.pop("pose"), **args)


def test_lifecycle_errors(tmp_path):
    rec = open_recorder(tmp_path / "life.rrd")
    with pytest.raises(RuntimeError, match="begin_episode"):
        rec.log_step(0, 0.0, (0, 0, 0))
    with pytest.raises(TypeError, match="CarNavConfig"):
        rec.begin_episode(LAYOUT, {"not": "a config"})  # type: ignore[arg-type]
    rec.begin_episode(LAYOUT, CFG)
    with pytest.raises(RuntimeError, match="log a step"):
        rec.log_diagnostics(diag())
    rec.close()
    rec.close()  # idempotent
    assert rec.closed
    with pytest.raises(RuntimeError, match="closed"):
        rec.log_step(0, 0.0, (0, 0, 0))
    with pytest.raises(TypeError, match="RecordingStream"):
        EpisodeRecorder("not a stream")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="needs a path"):
        open_recorder(None)
    with pytest.raises(ValueError, match="directory"):
        open_recorder(tmp_path)


def test_a_grid_spec_without_cells_is_rejected_before_anything_is_logged(tmp_path):
    path = tmp_path / "spec.rrd"
    with open_recorder(path) as rec:
        for bad in ({"cell": 0.0}, {"nx": 0}, {"ny": -3}):
            spec = SimpleNamespace(**{**vars(SPEC), **bad})
            with pytest.raises(ValueError, match="grid_spec=.* needs cell > 0"):
                rec.begin_episode(LAYOUT, CFG, spec)
        assert rec.episode == -1  # no episode was started
        assert rec.begin_episode(LAYOUT, CFG, SPEC) == 0
        rec.log_step(0, 0.0, (0.0, 0.0, 0.0))
    r = Recording(path)
    assert r.column("/episode/info", "TextDocument:text")[0] == [0]
    assert r.column("/world/grid", "Transform3D:scale")[2] == [[[0.5, 0.5, 1.0]]]


def test_episodes_follow_each_other_in_one_recording(tmp_path):
    path = tmp_path / "two.rrd"
    other = Layout(np.array([[1.0, 2.0, 0.5]]), (), (0, 0, 0), (5, 5), (-1, -1, 6, 6))
    with open_recorder(path) as rec:
        assert rec.begin_episode(LAYOUT, CFG, SPEC) == 0
        for k in range(5):
            rec.log_step(k, k * CFG.dt, (k, 0, 0), reward=0.5, reward_terms={"b": 1.0, "a": 2})
        assert rec.begin_episode(other, CFG) == 1
        for k in range(3):
            g = rec.log_step(k, k * CFG.dt, (0, k, 0), reward=-1.0, reward_terms={"a": 3.0})
        assert g == 7 and rec.steps_logged == 8
    r = Recording(path)
    steps, times, trans = r.column("/world/car", "Transform3D:translation")
    assert steps == list(range(8))
    # episode 1 starts one decision period after the last step of episode 0
    assert np.allclose(times, [0, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35], atol=1e-9)
    assert np.allclose(np.array(trans)[5:, 0, 1], [0, 1, 2])
    steps, _, circles = r.column("/world/obstacles/circles", "LineStrips2D:strips")
    assert steps == [0, 5] and [len(c) for c in circles] == [2, 1]
    assert r.column("/episode/info", "TextDocument:text")[0] == [0, 5]
    # reward series: names sorted from the first terms, then the weighted total
    names = r.static["/plots/reward"]["SeriesLines:names"]
    assert names == ["a", "b", "total (weighted)"]
    _, _, vals = r.column("/plots/reward", "Scalars:scalars")
    assert vals[0] == [2.0, 1.0, 0.5]
    assert vals[5][0] == 3.0 and math.isnan(vals[5][1]) and vals[5][2] == -1.0


def test_spawn_without_display_warns_and_still_saves(tmp_path, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(sys, "platform", "linux")
    assert not has_display()
    with pytest.warns(UserWarning, match="no display"):
        rec = open_recorder(tmp_path / "sub" / "spawn.rrd", spawn=True)
    rec.begin_episode(LAYOUT, CFG)
    rec.log_step(0, 0.0, (1.0, 2.0, 0.0))
    rec.close()
    assert Recording(tmp_path / "sub" / "spawn.rrd").column(
        "/world/car", "Transform3D:translation"
    )[0] == [0]
    monkeypatch.setenv("DISPLAY", ":0")
    assert has_display()
    with pytest.warns(UserWarning, match="no display"), pytest.raises(ValueError, match="path"):
        monkeypatch.delenv("DISPLAY")
        open_recorder(None, spawn=True)


def test_buffered_steps_reach_the_file_after_flush_interval(tmp_path, monkeypatch):
    """What a hard kill can lose is bounded by batch_steps and flush_interval_s."""
    clock = iter(range(10**6))  # a monotonic clock that advances 1 s per reading
    monkeypatch.setattr(viz_columns.time, "monotonic", lambda: float(next(clock)))
    slow, fast = tmp_path / "slow.rrd", tmp_path / "fast.rrd"
    recs = [
        open_recorder(slow, config=RecorderConfig(flush_interval_s=3600.0)),
        open_recorder(fast, config=RecorderConfig(flush_interval_s=0.5)),
    ]
    for rec in recs:
        rec.begin_episode(LAYOUT, CFG)
        for k in range(3):
            rec.log_step(k, k * CFG.dt, (k, 0.0, 0.0))
        rec.stream.flush()  # rerun's own flush only: what the recorder handed over so far
    assert Recording(slow).column("/world/car", "Transform3D:translation")[0] == []
    assert Recording(fast).column("/world/car", "Transform3D:translation")[0] == [0, 1, 2]
    recs[0].flush()  # the recorder's flush hands over its buffer too
    assert Recording(slow).column("/world/car", "Transform3D:translation")[0] == [0, 1, 2]
    for rec in recs:
        rec.close()


# ----------------------------------------------------------------------------- crash safety
_CHILD = textwrap.dedent(
    """
    import os, signal, sys
    import numpy as np
    from carnav_env.config import CarNavConfig
    from carnav_env.scenarios import Layout
    from carnav_env.viz import open_recorder
    mode, path = sys.argv[1], sys.argv[2]
    # Python keeps SIGINT ignored when it inherits it so (a job started with & by a shell
    # without job control): install Ctrl-C's usual handler, so the test does not depend on it
    signal.signal(signal.SIGINT, signal.default_int_handler)
    layout = Layout(np.zeros((0, 3)), (), (0, 0, 0), (5, 5), (-1, -1, 6, 6))
    rec = open_recorder(path)
    rec.begin_episode(layout, CarNavConfig())
    for k in range(100):
        rec.log_step(k, 0.05 * k, (0.1 * k, 0.0, 0.0), scan_points=np.ones((181, 2)))
        if k == 40 and mode == "sigint":
            os.kill(os.getpid(), signal.SIGINT)  # a real Ctrl-C: KeyboardInterrupt, uncaught
        if k == 40 and mode == "error":
            raise RuntimeError("crash mid-episode")
        if k == 29 and mode == "sigkill":
            rec.flush()
        if k == 34 and mode == "sigkill":
            os.kill(os.getpid(), signal.SIGKILL)
    """
)


@pytest.mark.parametrize(("mode", "expected"), [("sigint", 41), ("error", 41), ("sigkill", 30)])
def test_crashed_process_leaves_a_readable_recording(tmp_path, mode, expected):
    path = tmp_path / f"{mode}.rrd"
    env = {**os.environ, "PYTHONPATH": f"{REPO}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    proc = subprocess.run(
        [sys.executable, "-c", _CHILD, mode, str(path)],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode != 0, proc.stderr
    if mode == "sigkill":
        assert proc.returncode == -signal.SIGKILL
    else:
        assert ("KeyboardInterrupt" if mode == "sigint" else "crash mid-episode") in proc.stderr
    steps, _, trans = Recording(path).column("/world/car", "Transform3D:translation")
    if mode == "sigkill":  # everything up to the explicit flush, maybe a little more
        assert steps[:expected] == list(range(expected)) and len(steps) <= 35
    else:
        assert steps == list(range(expected))
        assert trans[-1][0][0] == pytest.approx(0.1 * (expected - 1), abs=1e-5)
