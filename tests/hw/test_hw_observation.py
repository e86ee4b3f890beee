"""Real scans on the env's beams, and decoded fixes and attitudes in the perception's types."""

import math

import numpy as np
import pytest

from carnav_env.config import LidarConfig
from carnav_env.sensors import beam_angles
from hw.observation import env_ranges, resample_scan, to_attitude, to_gnss_fix
from hw.types import FIX, NO_FIX, Imu, LaserScan, NavSatFix, Stamp

LIDAR = LidarConfig(n_beams=181, max_range=30.0)


def scan(ranges, angle_min=-math.pi / 2, inc=math.pi / 180, range_min=0.0):
    r = np.asarray(ranges, dtype=np.float32)
    return LaserScan(Stamp(1.0, 0), angle_min, inc, 0.0, 0.04, range_min, np.inf, r)


def test_a_scan_on_the_env_beams_maps_one_to_one():
    r = np.linspace(0.5, 29.0, 181, dtype=np.float32)
    out = env_ranges(scan(r), LIDAR)
    assert out.dtype == np.float32 and out.tobytes() == r.tobytes()


def test_no_echo_invalid_and_short_samples_read_max_range():
    r = np.full(181, 5.0, dtype=np.float32)
    r[[3, 4, 5, 6]] = [np.inf, np.nan, 0.2, 31.0]
    out = env_ranges(scan(r, range_min=0.5), LIDAR)
    assert out[[3, 4, 5, 6]].tolist() == [30.0] * 4
    assert np.all(np.delete(out, [3, 4, 5, 6]) == 5.0)


def test_a_finer_scanner_gives_each_beam_its_nearest_sample():
    # 0.5° scanner over ±90°: env beam i (1°) is scanner sample 2i.
    r = np.arange(361, dtype=np.float32) * 0.05 + 1.0
    out = env_ranges(scan(r, inc=math.pi / 360), LIDAR)
    assert out.tolist() == r[::2].tolist()


def test_beams_outside_a_narrower_aperture_read_max_range():
    # A ±45° scanner: only the middle 91 env beams see it.
    r = np.full(91, 7.0, dtype=np.float32)
    out = env_ranges(scan(r, angle_min=-math.pi / 4), LIDAR)
    angles = beam_angles(LIDAR)
    inside = np.abs(angles) <= math.pi / 4 + 1e-9
    assert inside.sum() == 91
    assert np.all(out[inside] == 7.0) and np.all(out[~inside] == 30.0)


def test_an_empty_or_degenerate_scan_is_all_no_echo():
    angles = beam_angles(LIDAR)
    assert np.all(resample_scan(scan([]), angles, 30.0) == 30.0)
    assert np.all(resample_scan(scan([1.0, 2.0], inc=0.0), angles, 30.0) == 30.0)


def test_fix_and_attitude_in_the_perception_types():
    fix = NavSatFix(Stamp(2.5, 7), FIX, 14.1, 100.7, 3.25)
    g = to_gnss_fix(fix, fallback_h=9.0)
    assert (g.lat_deg, g.lon_deg, g.h, g.stamp, g.valid) == (14.1, 100.7, 3.25, 2.5, True)
    unknown_h = NavSatFix(Stamp(3.0, 8), FIX, 14.1, 100.7, math.nan)
    assert to_gnss_fix(unknown_h, fallback_h=9.0).h == 9.0
    lost = NavSatFix(Stamp(3.5, 9), NO_FIX, math.nan, math.nan, math.nan)
    assert to_gnss_fix(lost, fallback_h=9.0).valid is False
    att = to_attitude(Imu(Stamp(1.0, 0), 0.01, -0.02, 1.5))
    assert tuple(att) == (0.01, -0.02, 1.5)


@pytest.mark.parametrize("n_beams", [91, 361])
def test_other_env_beam_counts_follow_the_config(n_beams):
    lidar = LidarConfig(n_beams=n_beams, max_range=30.0)
    r = np.full(721, 4.0, dtype=np.float32)  # 0.25° over ±90°
    out = env_ranges(scan(r, inc=math.pi / 720), lidar)
    assert out.shape == (n_beams,) and np.all(out == 4.0)
