"""The optional ``map`` / ``map_pose`` observation: the planner's contract, bit for bit.

The reference is the planner's development adapter (a copy of its ``map_window``,
below): the ``seen`` probability map from the grid's counts, rounded to bytes and
padded with zeros outside the grid, around the estimated pose of ``info``.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import carnav_env  # noqa: F401 - registers CarNav-v0
from carnav_env.config import CarNavConfig, GridConfig, MapObservationConfig, from_dict
from carnav_env.env import CarNavEnv
from carnav_env.grid import GridSpec, OccupancyGrid
from carnav_env.observation import observation_space
from carnav_env.observe import map_observation
from carnav_env.perception import scan_to_world
from carnav_env.raycast import WorldGeometry
from carnav_env.sensors import lidar_scan
from controllers import make_policy

MAP = CarNavConfig(map=MapObservationConfig(size=128))


def prototype_map_window(grid, pose, size):
    """The planner's prototype (tests/map_adapter.py of the planner branch), verbatim."""
    spec = grid.spec
    p8 = np.rint(255.0 * grid.probability("seen").astype(np.float64)).astype(np.uint8)
    x, y, th = (float(v) for v in pose[:3])
    ix0 = math.floor((x - spec.x_min) / spec.cell) - size // 2
    iy0 = math.floor((y - spec.y_min) / spec.cell) - size // 2
    out = np.zeros((1, size, size), dtype=np.uint8)
    r0, r1 = max(iy0, 0), min(iy0 + size, spec.ny)
    c0, c1 = max(ix0, 0), min(ix0 + size, spec.nx)
    if r0 < r1 and c0 < c1:
        out[0, r0 - iy0 : r1 - iy0, c0 - ix0 : c1 - ix0] = p8[r0:r1, c0:c1]
    corner_x = spec.x_min + ix0 * spec.cell
    corner_y = spec.y_min + iy0 * spec.cell
    return out, np.array([x - corner_x, y - corner_y, th], dtype=np.float32)


def naive_window(grid: OccupancyGrid, pose, size: int) -> np.ndarray:
    """Cell by cell from the per-cell counts, in plain Python: P = hits/seen, 0 outside."""
    spec, cfg = grid.spec, grid.cfg
    hits, seen, rets = grid.hits, grid.seen, grid.returns
    cx = math.floor((pose[0] - spec.x_min) / spec.cell)
    cy = math.floor((pose[1] - spec.y_min) / spec.cell)
    out = np.zeros((size, size), dtype=np.uint8)
    for r in range(size):
        iy = cy - size // 2 + r
        for q in range(size):
            ix = cx - size // 2 + q
            if not (0 <= ix < spec.nx and 0 <= iy < spec.ny):
                continue
            n = int(seen[iy, ix])
            if n >= cfg.min_seen and rets[iy, ix] >= cfg.min_returns:
                p = float(np.float32(int(hits[iy, ix]) / n))
                out[r, q] = int(np.rint(255.0 * p))
    return out


def _random_grid(rng: np.random.Generator, large: bool):
    """A grid with a random lattice, filled by scans from random poses in random clutter."""
    cell = float(rng.choice([0.25, 0.5, 1.0]))
    nx, ny = (int(v) for v in rng.integers(40, 160, 2))
    if large:  # tiles are allocated lazily beyond 256 tiles
        nx, ny = nx + 700, ny + 600
    x_min, y_min = (float(v) for v in rng.uniform(-50.0, 50.0, 2))
    spec = GridSpec(x_min, y_min, cell, nx, ny)
    lo = np.array([x_min, y_min])
    span = np.array([min(nx, 200) * cell, min(ny, 200) * cell])
    n = 40
    circles = np.column_stack([lo + rng.uniform(0, 1, (n, 2)) * span, rng.uniform(0.2, 2.0, n)])
    world = WorldGeometry(circles=circles)
    cfg = CarNavConfig(
        grid=GridConfig(
            cell=cell,
            min_seen=int(rng.integers(1, 4)),
            min_returns=int(rng.integers(1, 3)),
            placement=str(rng.choice(["centred", "forward"])),
        )
    )
    grid = OccupancyGrid(spec, cfg.grid)
    for k in range(60):
        # Poses in the clutter, a quarter beyond the extent's edges (beams clipped there).
        xy = lo + (rng.uniform(-0.2, 1.2, 2) if k % 4 == 0 else rng.uniform(0.3, 0.7, 2)) * span
        pose = np.array([*xy, rng.uniform(-math.pi, math.pi)])
        grid.update(
            scan_to_world(lidar_scan(pose, world, cfg.lidar), pose, cfg.lidar, cfg.vehicle), pose
        )
    return grid, lo, span


@pytest.mark.parametrize("seed", range(4))
def test_window_equals_a_naive_reference_on_random_grids_and_poses(seed):
    rng = np.random.default_rng(seed)
    grid, lo, span = _random_grid(rng, large=seed % 2 == 1)
    assert grid.seen_bytes.max() > 0
    spec = grid.spec
    corners = [
        (spec.x_min, spec.y_min),  # the lower-left corner of the extent
        (spec.x_min - 1e-9, spec.y_min - 1e-9),  # just outside it
        (spec.x_min + spec.nx * spec.cell - 1e-9, spec.y_min + spec.ny * spec.cell - 1e-9),
        (spec.x_min + spec.nx * spec.cell, spec.y_min + 0.5 * spec.ny * spec.cell),
        (spec.x_min - 10_000.0, spec.y_min + 10_000.0),  # far outside: all zeros
    ]
    poses = [np.array([x, y, 0.3]) for x, y in corners]
    poses += [np.array([*(lo + rng.uniform(-0.3, 1.3, 2) * span), 1.0]) for _ in range(25)]
    for k, pose in enumerate(poses):
        size = int(rng.choice([36, 37, 64, 128]))
        expected = naive_window(grid, pose, size)
        win = grid.window(pose, size)
        assert np.array_equal(win.data, expected), (seed, k, size)
        m, mp = map_observation(grid, pose, size)
        assert np.array_equal(m[0], expected)
        ref_map, ref_pose = prototype_map_window(grid, pose, size)
        assert m.tobytes() == ref_map.tobytes() and mp.tobytes() == ref_pose.tobytes(), k
    assert not grid.window(poses[4], 64).data.any()


@pytest.mark.parametrize(("scenario", "seed"), [("random", 1), ("crossing", 0), ("paper", 0)])
def test_map_observation_is_the_prototypes_and_leaves_the_other_keys_unchanged(scenario, seed):
    """The env with ``map`` on: the prototype's window of its own grid around
    ``info["estimated_pose"]`` (never the true pose); every other key, the reward and
    the episode are those of the env with the map off."""
    on, off = CarNavEnv(scenario, config=MAP), CarNavEnv(scenario)
    space = on.observation_space
    assert set(space.spaces) == {"scan", "grid", "state", "obstacles", "map", "map_pose"}
    assert set(off.observation_space.spaces) == {"scan", "grid", "state", "obstacles"}
    policy = make_policy("potential-field", MAP)
    obs_on, info_on = on.reset(seed=seed)
    obs_off, info_off = off.reset(seed=seed)
    lagging = 0
    for k in range(250):
        assert space.contains(obs_on), k
        ref_map, ref_pose = prototype_map_window(on.perception.grid, info_on["estimated_pose"], 128)
        assert obs_on["map"].tobytes() == ref_map.tobytes(), k
        assert obs_on["map_pose"].tobytes() == ref_pose.tobytes(), k
        truth, est = info_on["pose"], info_on["estimated_pose"]
        lagging += not np.array_equal(truth, est)
        for key, value in obs_off.items():
            assert obs_on[key].tobytes() == value.tobytes(), (k, key)
        action, _ = policy.predict(obs_on, deterministic=True)
        obs_on, r_on, t_on, tr_on, info_on = on.step(action)
        obs_off, r_off, t_off, tr_off, info_off = off.step(action)
        assert (r_on, t_on, tr_on) == (r_off, t_off, tr_off)
        if t_on or tr_on:
            break
    assert k > 60 and np.count_nonzero(obs_on["map"]) > 8  # it saw obstacles
    assert lagging > 0.9 * k  # the estimate (what the window follows) is not the truth


def test_map_observation_is_deterministic():
    def run():
        env = gym.make("CarNav-v0", scenario="dynamic", config=MAP)
        policy = make_policy("potential-field", MAP)
        obs, _ = env.reset(seed=5)
        frames = [obs["map"].tobytes() + obs["map_pose"].tobytes()]
        for _ in range(120):
            action, _ = policy.predict(obs, deterministic=True)
            obs, _, term, trunc, _ = env.step(action)
            frames.append(obs["map"].tobytes() + obs["map_pose"].tobytes())
            if term or trunc:
                break
        return frames

    a, b = run(), run()
    assert len(a) > 50 and a == b


def test_map_arrays_are_fresh_per_step():
    env = CarNavEnv("paper", config=MAP)
    obs0, _ = env.reset(seed=0)
    kept = obs0["map"].copy()
    obs1, *_ = env.step(np.array([1.0, 0.0], dtype=np.float32))
    assert obs1["map"] is not obs0["map"] and np.array_equal(obs0["map"], kept)
    assert obs0["map"].flags.c_contiguous and obs0["map"].shape == (1, 128, 128)


def test_map_config_validation_and_loading():
    assert CarNavConfig().map is None
    cfg = from_dict(CarNavConfig, {"map": {"size": 96}, "grid": {"cell": 0.25}})
    assert cfg.map == MapObservationConfig(size=96)
    low, high = observation_space(cfg)["map_pose"].low, observation_space(cfg)["map_pose"].high
    assert low.tolist() == [0.0, 0.0, -4.0] and high.tolist() == [24.0, 24.0, 4.0]
    assert observation_space(cfg)["map"].shape == (1, 96, 96)
    assert from_dict(CarNavConfig, {"map": None}).map is None
    for bad in (35, 0, 64.0, "128", 4096):
        with pytest.raises(ValueError, match=r"MapObservationConfig\.size"):
            MapObservationConfig(size=bad)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="map"):
        CarNavConfig(map={"size": 64})  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="unknown setting 'side'"):
        from_dict(CarNavConfig, {"map": {"side": 64}})
