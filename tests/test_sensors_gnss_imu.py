"""Simulated GNSS and IMU: conventions, lever arm, rate, fix loss, noise, errors."""

from __future__ import annotations

import math

import numpy as np
import pymap3d
import pytest

from carnav_env.config import GnssConfig, ImuConfig
from carnav_env.sensors import (
    Attitude,
    GnssFix,
    GnssState,
    antenna_position,
    gnss_fix,
    heading_to_yaw,
    imu_attitude,
    tangent_plane,
    yaw_to_heading,
)

ORIGIN = (14.036, 100.728, 2.0)


def _enu(fix: GnssFix, cfg: GnssConfig) -> np.ndarray:
    # Independent oracle: pymap3d, not our geodesy.
    return np.array(
        pymap3d.geodetic2enu(
            fix.lat_deg, fix.lon_deg, fix.h, cfg.origin_lat_deg, cfg.origin_lon_deg, cfg.origin_h
        )
    )


def test_noise_free_fix_is_the_antenna_position():
    cfg = GnssConfig(antenna_x=0.3, antenna_y=-0.2, antenna_h=1.1)
    pose = np.array([12.0, -7.5, math.radians(30.0)])
    fix, state = gnss_fix(pose, cfg, None, 0.0)
    c, s = math.cos(pose[2]), math.sin(pose[2])
    expected = [12.0 + 0.3 * c + 0.2 * s, -7.5 + 0.3 * s - 0.2 * c, 0.0]
    assert np.allclose(_enu(fix, cfg), expected, atol=1e-6)
    assert fix.valid and fix.stamp == 0.0 and state.last_fix == fix
    assert antenna_position(pose, cfg) == pytest.approx(expected)
    # The ground lies antenna_h below the origin, so the antenna sits on the tangent
    # plane (up = 0); the ellipsoid falls away below it by about d²/(2R).
    d2 = expected[0] ** 2 + expected[1] ** 2
    assert fix.h - cfg.origin_h == pytest.approx(d2 / (2 * 6.37e6), rel=0.01)


def test_default_origin_is_the_paper_site():
    cfg = GnssConfig()
    assert (cfg.origin_lat_deg, cfg.origin_lon_deg) == pytest.approx((14.036, 100.728))
    fix, _ = gnss_fix(np.zeros(3), cfg, GnssState(), 0.0)
    assert (fix.lat_deg, fix.lon_deg) == pytest.approx((14.036, 100.728), abs=1e-12)
    assert tangent_plane(cfg) is tangent_plane(GnssConfig())  # cached per config


def test_rate_holds_the_last_fix_between_measurements():
    cfg = GnssConfig(rate_hz=5.0)
    state, stamps, positions = None, [], []
    for k in range(21):  # 20 Hz decisions for 1 s, the car moving at 1 m/s east
        t = 0.05 * k
        fix, state = gnss_fix(np.array([t, 0.0, 0.0]), cfg, state, t)
        stamps.append(fix.stamp)
        positions.append(_enu(fix, cfg)[0])
        assert fix.valid
        assert 0.0 <= fix.age(t) < 0.2 + 1e-9
    assert sorted(set(stamps)) == pytest.approx([0.0, 0.2, 0.4, 0.6, 0.8, 1.0])
    # Held fixes report where the car was at the stamp, not where it is now.
    assert np.allclose(positions, stamps, atol=1e-6)


def test_fix_loss_is_flagged_and_holds_the_last_position():
    cfg = GnssConfig(fix_loss_prob=0.3)
    rng = np.random.default_rng(5)
    state = None
    n_lost, n = 0, 4000
    last_valid = None
    for k in range(n):
        t = 0.05 * k
        fix, state = gnss_fix(np.array([t, 2.0, 0.0]), cfg, state, t, rng)
        if k == 0:
            assert fix.valid  # the first fix of a run is never lost
        if fix.valid:
            assert fix.stamp == t
            last_valid = fix
        else:
            n_lost += 1
            assert (fix.lat_deg, fix.lon_deg, fix.h, fix.stamp) == last_valid[:4]
            assert fix.age(t) > 0.0
    # Binomial(3999, 0.3): mean 1200, sd 29; six sd either side.
    assert 1200 - 175 < n_lost < 1200 + 175


def test_position_noise_has_the_configured_spread():
    cfg = GnssConfig(noise_std=0.5)
    rng = np.random.default_rng(11)
    err = np.array(
        [_enu(gnss_fix(np.zeros(3), cfg, None, 0.0, rng)[0], cfg)[:2] for _ in range(3000)]
    )
    assert np.all(np.abs(err.mean(axis=0)) < 0.05)  # 5 standard errors of the mean
    assert np.allclose(err.std(axis=0), 0.5, rtol=0.06)
    assert abs(np.corrcoef(err.T)[0, 1]) < 0.07


def test_gnss_is_deterministic_given_the_rng():
    cfg = GnssConfig(noise_std=0.2, fix_loss_prob=0.2)

    def run(seed):
        rng, state, out = np.random.default_rng(seed), None, []
        for k in range(50):
            fix, state = gnss_fix(np.array([k * 0.1, 0.0, 0.3]), cfg, state, k * 0.05, rng)
            out.append(fix)
        return out

    assert run(3) == run(3)
    assert run(3) != run(4)


def test_gnss_bad_inputs():
    cfg = GnssConfig()
    fix, state = gnss_fix(np.zeros(3), cfg, None, 1.0)
    with pytest.raises(ValueError, match="before the last fix"):
        gnss_fix(np.zeros(3), cfg, state, 0.5)
    with pytest.raises(ValueError, match="rng"):
        gnss_fix(np.zeros(3), GnssConfig(noise_std=1.0), None, 0.0)
    with pytest.raises(ValueError, match="finite"):
        gnss_fix(np.array([np.nan, 0.0, 0.0]), cfg, None, 0.0)
    with pytest.raises(ValueError, match="t="):
        gnss_fix(np.zeros(3), cfg, None, math.inf)
    with pytest.raises(ValueError, match="max_distance"):
        gnss_fix(np.array([60_000.0, 0.0, 0.0]), cfg, None, 0.0)


@pytest.mark.parametrize(
    ("heading_deg", "yaw_deg"),
    [(0.0, 90.0), (90.0, 0.0), (45.0, 45.0), (180.0, -90.0), (-90.0, -180.0), (135.0, -45.0)],
)
def test_imu_reports_ned_yaw(heading_deg, yaw_deg):
    # docs/ALGORITHMS.md §1.3: ψ = π/2 − θ (east = 90°, north = 0°), wrapped to [-π, π).
    att = imu_attitude(np.array([0.0, 0.0, math.radians(heading_deg)]), ImuConfig())
    assert isinstance(att, Attitude)
    assert att.yaw == pytest.approx(math.radians(yaw_deg), abs=1e-12)
    assert (att.roll, att.pitch) == (0.0, 0.0)
    assert yaw_to_heading(att.yaw) == pytest.approx(
        (math.radians(heading_deg) + math.pi) % (2 * math.pi) - math.pi, abs=1e-12
    )


def test_yaw_heading_conversions_are_inverse():
    for th in np.linspace(-math.pi, math.pi, 37, endpoint=False):
        assert yaw_to_heading(heading_to_yaw(th)) == pytest.approx(th, abs=1e-12)


def test_imu_bias_and_true_attitude_are_added():
    cfg = ImuConfig(yaw_bias=0.1, roll_pitch_bias=-0.02)
    att = imu_attitude(np.array([0.0, 0.0, 0.0]), cfg, roll=0.05, pitch=-0.03)
    assert att.roll == pytest.approx(0.03)
    assert att.pitch == pytest.approx(-0.05)
    assert att.yaw == pytest.approx(math.pi / 2 + 0.1)
    # Near the wrap point the biased yaw still lies in [-π, π).
    att = imu_attitude(np.array([0.0, 0.0, -math.pi / 2]), ImuConfig(yaw_bias=0.2))
    assert att.yaw == pytest.approx(-math.pi + 0.2)


def test_imu_noise_has_the_configured_spread():
    cfg = ImuConfig(noise_std=0.01)
    rng = np.random.default_rng(2)
    a = np.array([imu_attitude(np.array([0.0, 0.0, 1.0]), cfg, rng) for _ in range(3000)])
    err = a - [0.0, 0.0, math.pi / 2 - 1.0]
    assert np.all(np.abs(err.mean(axis=0)) < 0.001)
    assert np.allclose(err.std(axis=0), 0.01, rtol=0.06)


def test_imu_bad_inputs():
    with pytest.raises(ValueError, match="rng"):
        imu_attitude(np.zeros(3), ImuConfig(noise_std=0.1))
    with pytest.raises(ValueError, match="heading"):
        imu_attitude(np.array([0.0, 0.0, np.nan]), ImuConfig())
    with pytest.raises(ValueError, match="roll"):
        imu_attitude(np.zeros(3), ImuConfig(), roll=math.inf)
