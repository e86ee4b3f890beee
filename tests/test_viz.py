"""Tests of carnav_env.viz: recordings are read back with rerun's own RrdReader."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import textwrap
import warnings
from collections import defaultdict
from pathlib import Path
from types import SimpleNamespace

import gymnasium as gym
import numpy as np
import pyarrow as pa
import pytest
import rerun as rr
from rerun.chunk import RrdReader

import carnav_env  # noqa: F401  (registers the ids)
from carnav_env.config import CarNavConfig, GridConfig
from carnav_env.geometry import world_to_body
from carnav_env.scenarios import Layout, box_polygon
from carnav_env.viz import (
    FORCE_NAMES,
    EpisodeRecorder,
    RecordEpisode,
    RecorderConfig,
    has_display,
    make_blueprint,
    open_recorder,
)

REPO = Path(__file__).resolve().parents[1]
CFG = CarNavConfig()
LAYOUT = Layout(
    circles=np.array([[6.0, 10.0, 1.0], [20.0, 20.0, 2.0]]),
    polygons=(box_polygon(12.0, 4.0, 3.0, 2.0, 0.3),),
    start=(0.0, 0.0, 0.0),
    target=(30.0, 30.0),
    bounds=(-5.0, -5.0, 35.0, 35.0),
    walls=True,
)
SPEC = SimpleNamespace(x_min=-15.0, y_min=-10.0, cell=0.5, nx=80, ny=60)


# ----------------------------------------------------------------------------- reading back
class Recording:
    """Rows of an .rrd per entity, read with rerun.chunk.RrdReader."""

    def __init__(self, path: Path) -> None:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # a crashed writer leaves no footer: rerun warns
            reader = RrdReader(path)
            self.recordings = reader.recordings()
            self.blueprints = reader.blueprints()
            self.static: dict[str, dict] = defaultdict(dict)
            self.rows: dict[str, list[dict]] = defaultdict(list)
            for ch in reader.stream().to_chunks():
                rb = ch.to_record_batch()
                data = {}
                for name, col in zip(rb.schema.names, rb.columns, strict=True):
                    if name == "sim_time":  # duration[ns] -> seconds, without precision loss
                        data[name] = [v / 1e9 for v in col.cast(pa.int64()).to_pylist()]
                    elif name != "rerun.controls.RowId":
                        data[name] = col.to_pylist()
                if ch.is_static:
                    for key, values in data.items():
                        self.static[ch.entity_path][key] = values[-1]
                else:
                    for i in range(ch.num_rows):
                        self.rows[ch.entity_path].append({k: v[i] for k, v in data.items()})
        for rows in self.rows.values():
            rows.sort(key=lambda r: r["step"])

    def column(self, entity: str, component: str) -> tuple[list[int], list[float], list]:
        """Steps, sim times [s] and values of the rows that carry ``component``."""
        rows = [r for r in self.rows[entity] if r.get(component) is not None]
        return (
            [r["step"] for r in rows],
            [r["sim_time"] for r in rows],
            [r[component] for r in rows],
        )

    def entities(self) -> set[str]:
        return set(self.rows) | set(self.static)


def angle_of(quaternion: list[float]) -> float:
    x, y, z, w = quaternion
    assert abs(x) < 1e-7 and abs(y) < 1e-7
    return math.atan2(2 * z * w, w * w - z * z)


def wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def diag(att=(3.0, 4.0), rep_f=(0.4, 0.0), rep_r=(0.0, 0.0), total=(3.4, 4.0), **kw):
    d = {
        "frame": "body",
        "points": {"front": (0.4, 0.0), "rear": (-0.4, 0.0)},
        "forces": {
            "attractive": att,
            "repulsive_front": rep_f,
            "repulsive_rear": rep_r,
            "total": total,
        },
        "emergency": True,
        "u1": 1.25,
        "u2": -0.5,
    }
    d.update(kw)
    return d


def synthetic_poses(n: int) -> list[tuple[float, float, float]]:
    return [(0.3 * k, 0.1 * k * k / n, wrap(0.2 * k)) for k in range(n)]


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
    """ALGORITHMS §2.1: cell (i, j) has its centre at (x_min + (i+½)c, y_min + (j+½)c)."""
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


def test_diagnostics_arrows_and_plots(tmp_path):
    path = tmp_path / "forces.rrd"
    cfg = RecorderConfig(force_scale=0.5, max_arrow_length=2.0)
    with open_recorder(path, config=cfg) as rec:
        rec.begin_episode(LAYOUT, CFG, SPEC)
        rec.log_step(0, 0.0, (0, 0, 0), estimated_pose=(1.0, 1.0, 0.0))
        rec.log_diagnostics(diag())
        rec.log_step(1, 0.05, (0, 0, 0), estimated_pose=(1.0, 1.0, 0.0))
        rec.log_diagnostics(None)  # the policy stopped reporting: arrows disappear
        rec.log_step(2, 0.1, (0, 0, 0), estimated_pose=(1.0, 1.0, 0.0))
        rec.log_diagnostics(diag(att=(0.0, -1.0)), step=1)  # explicit step, still buffered
    r = Recording(path)
    steps, _, origins = r.column("/world/estimate/forces", "Arrows2D:origins")
    _, _, vectors = r.column("/world/estimate/forces", "Arrows2D:vectors")
    assert steps == [0, 1, 1]
    # FORCE_NAMES order: attractive and repulsive_front at the front point, repulsive_rear
    # at the rear point, total at the front point
    assert np.allclose(origins[0], [[0.4, 0], [0.4, 0], [-0.4, 0], [0.4, 0]])
    # |(3,4)|·0.5 = 2.5 → clipped to 2.0; |(0.4,0)|·0.5 = 0.2; zero stays zero
    assert np.allclose(vectors[0][0], [1.2, 1.6]) and np.allclose(vectors[0][1], [0.2, 0.0])
    assert np.allclose(vectors[0][2], [0.0, 0.0])
    assert np.allclose(np.hypot(*np.array(vectors[0][3]).T), 2.0)
    assert sorted(len(v) for v in vectors[1:]) == [0, 4]
    assert r.column("/local/forces", "Arrows2D:vectors")[2][0] == vectors[0]
    steps, _, mags = r.column("/plots/forces", "Scalars:scalars")
    assert steps == [0, 1]
    assert np.allclose(mags[0], [5.0, 0.4, 0.0, math.hypot(3.4, 4.0)])
    assert np.allclose(r.column("/plots/command", "Scalars:scalars")[2][0], [1.25, -0.5, 1.0])
    names = r.static["/plots/forces"]["SeriesLines:names"]
    assert names == [f"|{n}|" for n in FORCE_NAMES]


@pytest.mark.parametrize(
    ("bad", "match"),
    [
        ({"frame": "world"}, "frame='world'"),
        ({"points": {"front": (0, 0)}}, "malformed"),
        ({"forces": {"attractive": (1, 1)}}, "malformed"),
        ({"forces": dict.fromkeys(FORCE_NAMES, (math.nan, 0.0))}, "finite"),
        ({"forces": dict.fromkeys(FORCE_NAMES, "ab")}, "malformed|finite"),
        ({"points": None}, "'points' and 'forces'"),
    ],
)
def test_malformed_diagnostics_are_rejected(tmp_path, bad, match):
    with open_recorder(tmp_path / "bad.rrd") as rec:
        rec.begin_episode(LAYOUT, CFG)
        rec.log_step(0, 0.0, (0, 0, 0))
        with pytest.raises(ValueError, match=match):
            rec.log_diagnostics(diag(**bad))
        with pytest.raises(ValueError, match="must be a dict"):
            rec.log_diagnostics([1, 2])  # type: ignore[arg-type]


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


def blueprint_of(path: Path) -> dict[str, dict]:
    """Components of the default blueprint stored in an .rrd, per blueprint entity."""
    reader = RrdReader(path)
    (store,) = reader.blueprints()
    out: dict[str, dict] = defaultdict(dict)
    for ch in reader.stream(store=store).to_chunks():
        rb = ch.to_record_batch()
        for name in rb.schema.names:
            if ":" in name:
                out[ch.entity_path][name] = rb.column(name).to_pylist()[-1]
    return out


def test_default_blueprint_opens_map_local_grid_and_plots(tmp_path):
    path = tmp_path / "bp.rrd"
    with open_recorder(path) as rec:
        rec.begin_episode(LAYOUT, CFG, SPEC)
        rec.log_step(0, 0.0, (0.0, 0.0, 0.0))
    bp = blueprint_of(path)
    views = {
        e: c["ViewBlueprint:display_name"][0]
        for e, c in bp.items()
        if "ViewBlueprint:display_name" in c
    }
    queries = {
        views[e.rsplit("/", 1)[0]]: c["ViewContents:query"]
        for e, c in bp.items()
        if e.endswith("/ViewContents") and "ViewContents:query" in c
    }
    assert queries == {
        "top-down map": ["/world/**"],
        "local grid (estimated body frame)": ["/local/**"],
        "speed [m/s] & steering [rad]": ["/plots/speed", "/plots/steer"],
        "virtual forces": ["/plots/forces"],
        "planner command": ["/plots/command"],
        "reward terms": ["/plots/reward"],
    }
    (map_id,) = [e for e, name in views.items() if name == "top-down map"]
    assert bp[map_id]["ViewBlueprint:space_origin"] == ["/"]
    # the map opens on the arena (-5..35 m) padded by 5 % of its size (2 m), given in the
    # y-flipped frame of the view origin "/"
    assert bp[f"{map_id}/VisualBounds2D"]["VisualBounds2D:range"] == [
        {"x_range": [-7.0, 37.0], "y_range": [-37.0, 7.0]}
    ]
    # the trajectory entity shows its whole history up to the time cursor
    ranges = bp[f"{map_id}/ViewContents/overrides/world/trajectory/visualizers"]
    assert ranges["VisibleTimeRanges:ranges"] == [
        {"timeline": "step", "range": {"start": None, "end": 0}},
        {"timeline": "sim_time", "range": {"start": None, "end": 0}},
    ]
    assert make_blueprint(None) is not None  # no bounds: the viewer fits the data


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
    import carnav_env.viz as viz

    clock = iter(range(10**6))  # a monotonic clock that advances 1 s per reading
    monkeypatch.setattr(viz.time, "monotonic", lambda: float(next(clock)))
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


# ----------------------------------------------------------------------------- the real env
def make_env(max_steps: int, **kw) -> gym.Env:
    return gym.make("CarNav-v0", scenario="paper", max_episode_steps=max_steps, **kw)


def drive(env: gym.Env, n: int, action=(0.6, 0.3)):
    obs, info = env.reset(seed=0)
    out = [(obs, None, info)]
    for _ in range(n):
        obs, reward, term, trunc, info = env.step(np.asarray(action, dtype=np.float32))
        out.append((obs, reward, info))
        if term or trunc:
            break
    return out


def test_record_episode_matches_the_env(tmp_path):
    path = tmp_path / "env.rrd"
    env = RecordEpisode(make_env(40), path, recording_id="env-test")
    trace = drive(env, 100)
    base = env.unwrapped
    last_obs, last_reward, last_info = trace[-1]
    last_points = base.last_scan_points.copy()
    last_prob = base.perception.grid.probability().copy()
    spec = base.perception.grid.spec
    env.close()
    assert len(trace) == 41  # reset + 40 steps, truncated by the time limit
    r = Recording(path)
    steps, times, trans = r.column("/world/car", "Transform3D:translation")
    assert steps == list(range(41))
    assert times[-1] == pytest.approx(last_info["sim_time"], abs=1e-9)
    # the car pose at the last step equals the env's
    assert np.allclose(trans[-1][0][:2], last_info["pose"][:2], atol=1e-5)
    q = r.column("/world/car", "Transform3D:quaternion")[2][-1][0]
    assert abs(wrap(angle_of(q) - last_info["pose"][2])) < 1e-6
    poses = np.array([t[2]["pose"] for t in trace])
    assert np.allclose(np.array(trans)[:, 0, :2], poses[:, :2], atol=1e-5)
    est = r.column("/world/estimate", "Transform3D:translation")[2][-1][0]
    assert np.allclose(est[:2], last_info["estimated_pose"][:2], atol=1e-5)
    # lidar hits: the perception's own world points
    hits = r.column("/world/lidar/hits", "Points2D:positions")[2]
    assert len(hits) == 41 and np.allclose(hits[-1], last_points, atol=1e-5)
    # local grid = the observation crop, exactly
    _, _, crops = r.column("/local/grid", "Image:buffer")
    assert len(crops) == 41
    assert np.array_equal(np.array(crops[-1][0], np.uint8).reshape(64, 64), last_obs["grid"][0])
    # global grid: every 10th step and at the end, round(255·P) of the env's perception
    gsteps, _, grids = r.column("/world/grid", "Image:buffer")
    assert gsteps == [0, 10, 20, 30, 40]
    expected = np.rint(np.clip(last_prob, 0, 1) * 255).astype(np.uint8)
    assert np.array_equal(np.array(grids[-1][0], np.uint8).reshape(spec.ny, spec.nx), expected)
    assert expected.max() > 0  # the obstacles ahead were seen
    (tx, ty, _) = r.column("/world/grid", "Transform3D:translation")[2][0][0]
    assert (tx, ty) == (spec.x_min, spec.y_min)
    # scalars: speed, steering and the reward terms of every step
    _, _, steer = r.column("/plots/steer", "Scalars:scalars")
    assert np.allclose([s[0] for s in steer], [t[2]["steer"] for t in trace])
    rsteps, _, rewards = r.column("/plots/reward", "Scalars:scalars")
    assert rsteps == list(range(1, 41))  # the reset has no reward
    names = r.static["/plots/reward"]["SeriesLines:names"]
    assert names == [*sorted(last_info["reward_terms"]), "total (weighted)"]
    assert rewards[-1][-1] == pytest.approx(last_reward)
    assert rewards[-1][:-1] == pytest.approx(
        [last_info["reward_terms"][k] for k in sorted(last_info["reward_terms"])]
    )
    walls = r.column("/world/bounds", "LineStrips2D:strips")[2][0][0]
    assert np.allclose(np.min(walls, 0), base.layout.bounds[:2])


def test_record_every_keeps_the_last_step(tmp_path):
    path = tmp_path / "every.rrd"
    env = RecordEpisode(make_env(10), path, record_every=3)
    trace = drive(env, 100)
    env.close()
    steps, _, trans = Recording(path).column("/world/car", "Transform3D:translation")
    assert steps == [0, 3, 6, 9, 10]
    assert np.allclose(trans[-1][0][:2], trace[-1][2]["pose"][:2], atol=1e-5)


def test_policy_diagnostics_land_on_the_step_they_describe(tmp_path):
    """The callable is read right after predict: its forces belong to the current obs."""
    path = tmp_path / "diag.rrd"
    seen = []

    def report():
        k = len(seen)  # number of env.step calls so far = the step of the current obs
        seen.append(k)
        return diag(att=(float(k), 0.0))

    env = RecordEpisode(make_env(6), path, diagnostics=report)
    drive(env, 100)
    env.log_diagnostics(diag())  # after the episode ended: ignored
    env.close()
    steps, _, mags = Recording(path).column("/plots/forces", "Scalars:scalars")
    assert steps == [0, 1, 2, 3, 4, 5]
    assert [m[0] for m in mags] == [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]


def test_error_inside_step_flushes_before_it_propagates(tmp_path):
    """E.g. Ctrl-C in a notebook: the recorder is never closed, the file still reads."""

    class Interrupt(gym.Wrapper):
        calls = 0

        def step(self, action):
            self.calls += 1
            if self.calls == 12:  # 11 steps went through
                raise KeyboardInterrupt
            return self.env.step(action)

    path = tmp_path / "interrupt.rrd"
    env = RecordEpisode(Interrupt(make_env(100)), path)
    with pytest.raises(KeyboardInterrupt):
        drive(env, 100)
    steps, _, trans = Recording(path).column("/world/car", "Transform3D:translation")
    assert steps == list(range(12))
    assert np.allclose(trans[-1][0][:2], env.unwrapped._pose[:2], atol=1e-5)
    env.close()


def test_exception_in_the_rollout_loop_leaves_a_complete_file(tmp_path):
    path = tmp_path / "loop.rrd"
    with pytest.raises(RuntimeError, match="policy bug"), RecordEpisode(make_env(100), path) as env:
        env.reset(seed=0)
        for k in range(1, 100):
            _, _, _, _, info = env.step(np.array([0.5, 0.0], dtype=np.float32))
            if k == 20:
                raise RuntimeError("policy bug")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # closed properly: footer present, no warning
        steps, _, trans = Recording(path).column("/world/car", "Transform3D:translation")
    assert steps == list(range(21))
    assert np.allclose(trans[-1][0][:2], info["pose"][:2], atol=1e-5)


def test_sb3_evaluation_is_recorded_like_the_baseline(tmp_path):
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.vec_env import DummyVecEnv

    class Straight:
        def predict(self, obs, state=None, episode_start=None, deterministic=False):
            return np.tile([[0.5, 0.1]], (len(obs["state"]), 1)).astype(np.float32), state

    path = tmp_path / "sb3.rrd"
    venv = DummyVecEnv([lambda: RecordEpisode(make_env(15), path)])
    rewards, lengths = evaluate_policy(
        Straight(), venv, n_eval_episodes=2, return_episode_rewards=True, warn=False
    )
    venv.close()
    assert lengths == [15, 15]
    r = Recording(path)
    steps, _, _ = r.column("/world/car", "Transform3D:translation")
    # two full episodes (reset + 15 steps each) and the reset the VecEnv did afterwards
    assert steps == list(range(33))
    assert r.column("/episode/info", "TextDocument:text")[0] == [0, 16, 32]
    _, _, rew = r.column("/plots/reward", "Scalars:scalars")
    assert sum(v[-1] for v in rew[:15]) == pytest.approx(rewards[0])


def test_wrapper_arguments_are_checked(tmp_path):
    with pytest.raises(TypeError, match="CarNav env"):
        RecordEpisode(gym.make("CartPole-v1"), tmp_path / "x.rrd")
    with pytest.raises(ValueError, match="record_every=0"):
        RecordEpisode(make_env(5), tmp_path / "x.rrd", record_every=0)
    rec = open_recorder(tmp_path / "y.rrd")
    with pytest.raises(ValueError, match="only when RecordEpisode opens"):
        RecordEpisode(make_env(5), rec, grid_every=3)
    env = RecordEpisode(make_env(5, config=CarNavConfig(grid=GridConfig(cell=1.0))), rec)
    drive(env, 10)
    env.close()
    assert rec.closed  # close_recorder defaults to True
