"""Dynamic worlds, perception: no trails behind movers, tracking (docs/ALGORITHMS.md §2.5)."""

from __future__ import annotations

import dataclasses
import math

import gymnasium as gym
import numpy as np
import pytest
from scipy import ndimage

import carnav_env  # noqa: F401
from carnav_env.config import CarNavConfig, GridConfig, LidarConfig, VehicleParams
from carnav_env.observation import (
    OBSTACLE_FIELDS,
    OBSTACLE_INDEX,
    OBSTACLE_SLOTS,
    observation_space,
    obstacle_rows,
)
from carnav_env.perception import (
    GridSpec,
    ObstacleTracker,
    PerceptionPipeline,
    TrackerConfig,
    scan_to_world,
)
from carnav_env.raycast import WorldGeometry
from carnav_env.scenarios import Layout, Mover
from carnav_env.sensors import Attitude, gnss_fix, heading_to_yaw, lidar_scan

LIDAR = LidarConfig()
VEHICLE = VehicleParams()
SPEC = GridSpec(-50.0, -50.0, 0.5, 200, 200)
STILL = np.zeros(2, np.float32)


def _tracker(**kw) -> ObstacleTracker:
    return ObstacleTracker(TrackerConfig(**kw), SPEC, LIDAR)


def _detect(tracker, pose, geometry):
    """Detections of one exact scan from ``pose`` (scanner at the lidar mount)."""
    ranges = lidar_scan(np.asarray(pose, float), geometry, LIDAR)
    scan = scan_to_world(ranges, pose, LIDAR, VEHICLE)
    return tracker.detect(scan.points, scan.origin, pose[2], ranges)


def _geometry(circles=(), segments=()):
    return WorldGeometry(
        np.asarray(circles, float).reshape(-1, 3), np.asarray(segments, float).reshape(-1, 4)
    )


# --------------------------------------------------------------------------- detection
def test_clusters_are_the_8_connected_components_of_the_hit_cells():
    """Oracle: scipy.ndimage.label of the occupied-cell image, 8-connectivity."""
    rng = np.random.default_rng(0)
    tracker = _tracker(max_size=1e3, min_points=1, max_range=1e3)
    no_echo = np.full(LIDAR.n_beams, LIDAR.max_range)
    for trial in range(20):
        n = int(rng.integers(1, 150))
        # Clumps of points so that some cells touch by an edge, some by a corner only.
        centres = rng.uniform(-6.0, 6.0, (int(rng.integers(1, 8)), 2))
        pts = centres[rng.integers(0, len(centres), n)] + rng.normal(0.0, 0.6, (n, 2))
        det = tracker.detect(pts, (0.0, -40.0), 0.5 * math.pi, no_echo)
        ix, iy = SPEC.index(pts[:, 0], pts[:, 1])
        img = np.zeros(SPEC.shape, bool)
        img[iy, ix] = True
        labels, n_lab = ndimage.label(img, np.ones((3, 3)))
        assert det.shape == (n_lab, 5), trial
        # min_points counts returns per component.
        per_comp = np.bincount(labels[iy, ix], minlength=n_lab + 1)[1:]
        strict = _tracker(max_size=1e3, min_points=3, max_range=1e3)
        assert strict.detect(pts, (0.0, -40.0), 0.5 * math.pi, no_echo).shape[0] == int(
            np.sum(per_comp >= 3)
        )


@pytest.mark.parametrize("distance", [4.0, 8.0, 15.0])
@pytest.mark.parametrize("bearing_deg", [-50.0, 0.0, 35.0])
def test_a_disc_is_detected_at_its_centre_with_its_radius(distance, bearing_deg):
    b = math.radians(bearing_deg)
    ox = LIDAR.mount_x
    c = (ox + distance * math.cos(b), distance * math.sin(b), 1.0)
    (det,) = _detect(_tracker(), (0.0, 0.0, 0.0), _geometry([c]))
    assert math.dist(det[:2], c[:2]) < 0.04 + 0.01 * distance
    assert det[2] == pytest.approx(1.0, abs=0.06 + 0.006 * distance)
    assert det[3] == 0.0
    spacing = (distance - 1.0) * LIDAR.angle_increment  # at the mean depth of the outline
    assert det[4] == pytest.approx(0.05**2 + spacing**2 / 12, rel=0.2)


def test_a_box_seen_face_on_gives_a_point_that_moves_with_it():
    """A 0.8 m (along the beam) × 1.2 m box 10 m ahead, seen as a disc behind its face.

    Disc model: the face subtends 2δ with tan δ ≈ 0.6/10 (+ half a beam), so
    R = d sin δ/(1 − sin δ) ≈ 0.69 m; the centre lies R behind the face.
    """
    tracker = _tracker()
    out = []
    for dy in (0.0, 0.3, 0.6):
        x0, x1, y0, y1 = 10.0, 10.8, -0.6 + dy, 0.6 + dy
        segs = [(x0, y0, x1, y0), (x1, y0, x1, y1), (x1, y1, x0, y1), (x0, y1, x0, y0)]
        (det,) = _detect(tracker, (0.0, 0.0, 0.0), _geometry(segments=segs))
        out.append(det)
        assert 0.6 <= det[2] <= 0.75
        assert det[0] == pytest.approx(x0 + det[2], abs=0.05)
        assert det[1] == pytest.approx(dy, abs=0.1)  # edges quantised to 0.17 m beams
    shifts = np.diff(np.array(out)[:, 1])
    assert np.allclose(shifts, 0.3, atol=0.1)


def test_walls_far_returns_and_single_returns_are_not_tracked():
    tracker = _tracker()
    wall = _geometry(segments=[(6.0, -5.0, 6.0, 5.0)])  # 10 m long: structure
    assert _detect(tracker, (0.0, 0.0, 0.0), wall).shape[0] == 0
    far = _geometry([(30.0, 0.0, 1.0)])  # beyond max_range = 25 m
    assert _detect(tracker, (0.0, 0.0, 0.0), far).shape[0] == 0
    assert _detect(_tracker(max_range=40.0), (0.0, 0.0, 0.0), far).shape[0] == 1
    one = np.array([[5.0, 0.0]])
    no_echo = np.full(LIDAR.n_beams, LIDAR.max_range)
    assert tracker.detect(one, (0.0, 0.0), 0.0, no_echo).shape[0] == 0  # min_points = 2


def test_outlines_cut_by_the_field_of_view_or_hidden_are_truncated():
    tracker = _tracker()
    ox = LIDAR.mount_x
    # Straddles the right edge of the 180° field of view.
    (edge,) = _detect(tracker, (0.0, 0.0, 0.0), _geometry([(ox + 0.3, -6.0, 1.0)]))
    assert edge[3] == 1.0
    # Half hidden behind a nearer disc: the far one is truncated, the near one is not.
    dets = _detect(
        tracker, (0.0, 0.0, 0.0), _geometry([(ox + 5.0, 0.6, 0.5), (ox + 12.0, 0.0, 1.0)])
    )
    dets = dets[np.argsort(dets[:, 0])]
    assert dets.shape[0] == 2 and dets[0, 3] == 0.0 and dets[1, 3] == 1.0
    (free,) = _detect(tracker, (0.0, 0.0, 0.0), _geometry([(ox + 12.0, 0.0, 1.0)]))
    assert free[3] == 0.0


# --------------------------------------------------------------------------- filtering
def _reference_kf(zs, variances, dt, q, v0_var):
    """Constant-velocity Kalman filter with full 4 × 4 matrices (independent oracle)."""
    f = np.eye(4)
    f[0, 2] = f[1, 3] = dt
    q1 = q * np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])
    qm = np.zeros((4, 4))
    qm[np.ix_([0, 2], [0, 2])] = q1
    qm[np.ix_([1, 3], [1, 3])] = q1
    h = np.zeros((2, 4))
    h[0, 0] = h[1, 1] = 1.0
    x = np.array([zs[0][0], zs[0][1], 0.0, 0.0])
    p = np.diag([variances[0], variances[0], v0_var, v0_var])
    for z, r in zip(zs[1:], variances[1:], strict=True):
        x = f @ x
        p = f @ p @ f.T + qm
        s = h @ p @ h.T + r * np.eye(2)
        k = p @ h.T @ np.linalg.inv(s)
        x = x + k @ (np.asarray(z) - h @ x)
        p = (np.eye(4) - k @ h) @ p
    return x, p


def test_kalman_filter_equals_a_matrix_implementation():
    rng = np.random.default_rng(3)
    cfg = TrackerConfig(accel_std=0.4, initial_speed_std=1.2, gate=5.0)
    tracker = ObstacleTracker(cfg, SPEC, LIDAR)
    dt = 0.05
    truth = np.array([3.0, -2.0]) + np.outer(np.arange(40) * dt, [0.8, -0.5])
    zs = truth + rng.normal(0.0, 0.05, truth.shape)
    variances = rng.uniform(0.001, 0.01, len(zs))
    for z, r in zip(zs, variances, strict=True):
        tracker.integrate([[z[0], z[1], 0.7, 0.0, r]], dt)
    (track,) = tracker.tracks()
    x, p = _reference_kf(zs, variances, dt, cfg.accel_std**2, cfg.initial_speed_std**2)
    np.testing.assert_allclose(track.position, x[:2], atol=1e-9)
    np.testing.assert_allclose(track.velocity, x[2:], atol=1e-9)
    assert track.position_std == pytest.approx(math.sqrt(p[0, 0]), rel=1e-9)
    assert track.velocity_std == pytest.approx(math.sqrt(p[2, 2]), rel=1e-9)
    assert np.linalg.norm(track.velocity - [0.8, -0.5]) < 0.2
    assert track.hits == 40 and track.age == pytest.approx(39 * dt)


def test_track_life_cycle_gate_capacity_and_coasting():
    cfg = TrackerConfig(confirm_hits=3, max_misses=2, gate=1.0, max_tracks=3)
    tr = ObstacleTracker(cfg, SPEC, LIDAR)
    var = 0.01
    a, b = [0.0, 0.0, 0.5, 0.0, var], [5.0, 0.0, 0.5, 0.0, var]
    tr.integrate([a, b], 0.05)
    assert len(tr.tracks()) == 2 and not tr.tracks(confirmed_only=True)
    tr.integrate([a], 0.05)  # b's tentative track misses once: dropped
    assert [t.track_id for t in tr.tracks()] == [0]
    tr.integrate([a], 0.05)
    assert [t.track_id for t in tr.tracks(confirmed_only=True)] == [0]
    # A detection outside the gate starts a new track instead of updating track 0.
    tr.integrate([[a[0] + 1.5, 0.0, 0.5, 0.0, var]], 0.05)
    assert sorted(t.track_id for t in tr.tracks()) == [0, 2]
    # Track 0 coasts (its miss counter grows) and is dropped after max_misses + 1 misses.
    p0 = tr.tracks()[0].position.copy()
    v0 = tr.tracks()[0].velocity.copy()
    tr.coast(0.1)
    (t0,) = [t for t in tr.tracks() if t.track_id == 0]
    np.testing.assert_allclose(t0.position, p0 + 0.1 * v0)
    assert t0.misses == 2
    tr.coast(0.1)
    assert not tr.tracks()
    # Capacity: four new detections, three slots.
    dets = [[10.0 * k, 20.0, 0.5, 0.0, var] for k in range(4)]
    tr.integrate(dets, 0.05)
    assert len(tr.tracks()) == 3
    # A truncated detection keeps a track alive but neither updates nor starts one.
    tr.reset()
    for _ in range(3):
        tr.integrate([a], 0.05)
    before = tr.tracks()[0]
    tr.integrate([[a[0] + 0.3, 0.0, 0.9, 1.0, var], [30.0, 30.0, 0.5, 1.0, var]], 0.05)
    (after,) = tr.tracks()
    assert after.misses == 0 and after.hits == before.hits and after.radius == before.radius
    np.testing.assert_allclose(after.position, before.position + 0.05 * before.velocity)
    assert tr.tracks()[0].track_id == 0  # ids restart at reset


def test_closest_pairs_are_associated_first():
    tr = _tracker(gate=2.0, confirm_hits=1)
    var = 0.0001
    tr.integrate([[0.0, 0.0, 0.5, 0.0, var], [1.5, 0.0, 0.5, 0.0, var]], 0.05)
    # Detection at 0.9 is within the gate of both; the pair (track at 1.5, 1.4) is closer.
    tr.integrate([[0.9, 0.0, 0.5, 0.0, var], [1.4, 0.0, 0.5, 0.0, var]], 0.05)
    pos = {t.track_id: t.position[0] for t in tr.tracks()}
    assert pos[0] == pytest.approx(0.9, abs=0.03) and pos[1] == pytest.approx(1.4, abs=0.03)


def test_observation_rows_are_the_nearest_tracks_in_the_body_frame():
    tr = _tracker(confirm_hits=2, gate=0.5)
    dets = [[x, y, r, 0.0, 0.01] for x, y, r in [(3, 4, 0.5), (-6, 1, 2.0), (1, -1, 0.3)]]
    far = [[90.0 + 0.01 * k, -300.0, 20.0, 0.0, 0.01] for k in range(2)]
    for k in range(3):
        moved = [[d[0] + 0.05 * k, d[1] - 0.02 * k, *d[2:]] for d in dets]
        tr.integrate(moved + [far[0]], 0.05)
    tr.integrate([[-20.0, 0.0, 0.5, 0.0, 0.01]], 0.05)  # tentative: never reported
    pose = np.array([0.5, -0.5, 2.0])
    flat = tr.observation(pose)
    assert flat.dtype == np.float32 and flat.shape == (OBSTACLE_SLOTS * len(OBSTACLE_FIELDS),)
    assert observation_space(CarNavConfig())["obstacles"].contains(flat)
    rows = obstacle_rows(flat)
    assert rows.shape == (OBSTACLE_SLOTS, len(OBSTACLE_FIELDS))
    np.testing.assert_array_equal(rows[1], flat[6:12])
    confirmed = tr.tracks(confirmed_only=True)
    assert len(confirmed) == 4
    c, s = math.cos(pose[2]), math.sin(pose[2])
    rot = np.array([[c, s], [-s, c]])
    key = [np.linalg.norm(t.position - pose[:2]) - t.radius for t in confirmed]
    ordered = [confirmed[i] for i in np.argsort(key)]
    for row, t in zip(rows, ordered, strict=False):
        want = np.concatenate([rot @ (t.position - pose[:2]), rot @ t.velocity, [t.radius, 1.0]])
        want = np.clip(want, [-100, -100, -10, -10, 0, 0], [100, 100, 10, 10, 10, 1])
        np.testing.assert_allclose(row, want, atol=1e-5)
    far_row = rows[3]
    assert abs(far_row[OBSTACLE_INDEX["x"]]) == 100.0 and far_row[OBSTACLE_INDEX["radius"]] == 10.0
    assert np.all(rows[4:] == 0.0)
    assert not np.shares_memory(flat, tr.observation(pose))
    with pytest.raises(ValueError, match="dimension"):
        obstacle_rows(np.zeros(7))


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"max_range": 0.0}, "max_range"),
        ({"gate": float("nan")}, "gate"),
        ({"accel_std": -1.0}, "accel_std"),
        ({"confirm_hits": 0}, "confirm_hits"),
        ({"max_misses": -1}, "max_misses"),
        ({"max_tracks": 2.5}, "max_tracks"),
        ({"radius_gain": 0.0}, "radius_gain"),
        ({"occlusion_margin": float("inf")}, "occlusion_margin"),
    ],
)
def test_tracker_config_rejects_bad_values(kwargs, field):
    with pytest.raises(ValueError, match=field):
        TrackerConfig(**kwargs)


def test_tracker_rejects_bad_inputs():
    tr = _tracker()
    with pytest.raises(ValueError, match="dt"):
        tr.integrate(np.zeros((0, 5)), 0.0)
    with pytest.raises(ValueError, match="shape"):
        tr.integrate(np.zeros((1, 4)), 0.05)
    with pytest.raises(ValueError, match="variance"):
        tr.integrate([[0.0, 0.0, 0.5, 0.0, 0.0]], 0.05)
    with pytest.raises(ValueError, match="finite"):
        tr.detect([[np.nan, 0.0]], (0.0, 0.0), 0.0, np.full(LIDAR.n_beams, 80.0))
    with pytest.raises(ValueError, match="ranges"):
        tr.detect([[1.0, 0.0]], (0.0, 0.0), 0.0, np.full(5, 80.0))
    with pytest.raises(ValueError, match="pose"):
        tr.observation([0.0, np.inf, 0.0])


# --------------------------------------------------------------------------- in the env
def _drive(env, seed, policy=None, action=STILL, steps=400):
    obs, info = env.reset(seed=seed)
    state = None
    for _ in range(steps):
        a = action
        if policy is not None:
            a, state = policy.predict(obs, state)
        obs, _, term, trunc, info = env.step(a)
        yield obs, info
        if term or trunc:
            return


def test_static_obstacles_come_out_with_about_zero_velocity():
    from controllers.reference import PotentialFieldPolicy

    env = gym.make("CarNav-v0", scenario="paper")
    speeds, errors = [], []
    discs = env.unwrapped.scenario.sample(None)
    reached = False
    for _obs, info in _drive(env, 0, policy=PotentialFieldPolicy(), steps=800):
        reached = info["goal_reached"]
        for t in env.unwrapped.perception.tracker.tracks(confirmed_only=True):
            if t.age >= 1.0:
                speeds.append(np.linalg.norm(t.velocity))
                errors.append(np.min(np.linalg.norm(discs.circles[:, :2] - t.position, axis=1)))
                assert t.radius == pytest.approx(1.0, abs=0.15)
    assert reached
    assert len(speeds) > 300  # both discs tracked for many seconds
    assert np.median(speeds) < 0.1 and max(speeds) < 0.25
    assert max(errors) < 0.2


@pytest.mark.parametrize("speed", [0.0, 0.5])
def test_a_crossing_movers_velocity_is_estimated_within_0_2_after_a_second(speed):
    env = gym.make("CarNav-v0", scenario="crossing")
    for seed in range(3):
        n = 0
        for obs, info in _drive(env, seed, action=np.array([speed, 0.0], np.float32)):
            lay = env.unwrapped.layout
            t = info["sim_time"]
            centre = lay.mover_centres(t)[0]
            v_true = lay.movers[0].motion.velocity(t)
            tracks = env.unwrapped.perception.tracker.tracks(confirmed_only=True)
            near = [tr for tr in tracks if np.linalg.norm(tr.position - centre) < 1.0]
            assert len(near) <= 1
            if not near or not 1.0 <= near[0].age <= 5.0:
                continue
            n += 1
            assert np.linalg.norm(near[0].velocity - v_true) < 0.2, (seed, t)
            # The observation row of that track: body frame of the estimated pose.
            th = info["estimated_pose"][2]
            c, s = math.cos(th), math.sin(th)
            row = obstacle_rows(obs["obstacles"])[0]
            assert row[OBSTACLE_INDEX["valid"]] == 1.0
            vb = (c * v_true[0] + s * v_true[1], -s * v_true[0] + c * v_true[1])
            assert np.hypot(row[2] - vb[0], row[3] - vb[1]) < 0.2
        assert n >= 60, seed  # tracked for at least 3 s of the window


@dataclasses.dataclass(frozen=True)
class _ParkThenGo:
    """Parked at ``point`` until ``t_go``, then constant ``velocity``."""

    point: tuple[float, float]
    t_go: float
    velocity: tuple[float, float]

    def position(self, t):
        t = np.maximum(np.asarray(t, float) - self.t_go, 0.0)[..., None]
        return np.asarray(self.point) + t * np.asarray(self.velocity)

    def velocity_at(self, t):
        return np.where(np.asarray(t, float)[..., None] > self.t_go, self.velocity, 0.0)

    def velocity(self, t):
        return self.velocity_at(t)


@dataclasses.dataclass(frozen=True)
class _OneMover:
    motion: _ParkThenGo

    def sample(self, rng):
        return Layout(
            np.zeros((0, 3)),
            (),
            (0.0, 0.0, 0.0),
            (40.0, 0.0),
            (-10.0, -20.0, 40.0, 20.0),
            movers=(Mover(self.motion, radius=0.5),),
        )


@pytest.mark.parametrize("normalisation", ["seen", "logodds"])
def test_the_grid_leaves_no_permanent_trail_behind_a_mover(normalisation):
    """A disc parks 3 s in front of the still car, then leaves sideways at 1 m/s."""
    cfg = CarNavConfig(grid=GridConfig(normalisation=normalisation))
    motion = _ParkThenGo((8.0, 0.0), 3.0, (0.0, 1.0))
    env = gym.make("CarNav-v0", scenario=_OneMover(motion), config=cfg)
    env.reset(seed=0)
    grid = env.unwrapped.perception.grid
    tau = grid.threshold()
    for _ in range(60):  # 3 s parked
        env.step(STILL)
    occupied = grid.obstacle_mask()
    assert occupied.sum() >= 2  # the disc's face is an obstacle
    cells = np.nonzero(occupied)
    hits_parked = grid.hits[cells].copy()
    trail_seen_at = {}
    last_hit = np.zeros(len(cells[0]), int)
    for k in range(1, 141):  # 7 s after leaving
        before = grid.hits[cells].copy()
        env.step(STILL)
        last_hit[grid.hits[cells] > before] = k
        p = grid.probability()[cells]
        for i in np.flatnonzero(p < tau):
            trail_seen_at.setdefault(int(i), k)
    # Every cell the disc occupied decayed below the threshold once seen empty again.
    assert len(trail_seen_at) == len(cells[0])
    # Nothing left anywhere but next to where the disc is now.
    iy, ix = np.nonzero(grid.obstacle_mask())
    now = motion.position(env.unwrapped._sim_time)
    centres = np.stack(grid.spec.centre(ix, iy), axis=1)
    assert np.all(np.linalg.norm(centres - now, axis=1) < 0.5 + grid.spec.cell)
    assert np.all(grid.returns[cells] > 0)  # the paper's raw count never forgets
    if normalisation == "seen":
        # P = hits/seen and seen grows by one per empty scan: below τ = 1/2 after
        # hits + 1 empty scans after the last hit (a few more while the disc shadows it).
        empty = grid.seen[cells] - grid.hits[cells]
        hits = grid.hits[cells]
        assert np.all(hits >= hits_parked)
        np.testing.assert_allclose(grid.probability()[cells], hits / (hits + empty), rtol=1e-6)
        for i, k in trail_seen_at.items():
            assert hits[i] + 1 <= k - last_hit[i] <= hits[i] + 1 + 10, i
    else:
        # ℓ was clipped at +4; each empty scan adds −0.41: P < 0.65 after 9 empty scans.
        need = math.ceil((4.0 - math.log(0.65 / 0.35)) / 0.41)
        assert need == 9
        for i, k in trail_seen_at.items():
            assert need <= k - last_hit[i] <= need + 10, i


def test_an_invalid_fix_coasts_the_tracks_and_drops_them():
    cfg = CarNavConfig()
    pipe = PerceptionPipeline(cfg, SPEC)
    geometry = _geometry([(8.0, 2.0, 0.8)])
    pose = np.array([0.0, 0.0, 0.3])
    ranges = lidar_scan(pose, geometry, cfg.lidar)
    attitude = Attitude(0.0, 0.0, heading_to_yaw(pose[2]))
    fix, _ = gnss_fix(pose, cfg.gnss, None, 0.0, np.random.default_rng(0))
    for _ in range(4):
        res = pipe.step(ranges, fix, attitude)
    assert obstacle_rows(res.obstacles)[0, OBSTACLE_INDEX["valid"]] == 1.0
    np.testing.assert_allclose(
        obstacle_rows(res.obstacles)[0, :2],
        [math.cos(0.3) * 8 + math.sin(0.3) * 2, -math.sin(0.3) * 8 + math.cos(0.3) * 2],
        atol=0.1,
    )
    lost = fix._replace(valid=False)
    for _ in range(cfg_misses := pipe.tracker.config.max_misses):
        res = pipe.step(ranges, lost, attitude)
        assert obstacle_rows(res.obstacles)[0, OBSTACLE_INDEX["valid"]] == 1.0
        assert not res.updated
    assert cfg_misses == 5
    res = pipe.step(ranges, lost, attitude)
    assert np.all(res.obstacles == 0.0)
    pipe.reset()
    assert not pipe.tracker.tracks()
