"""End to end: `carnav hw --emulate --scenario paper --policy potential-field` reaches the target.

One lock-step run of the CLI with a raw log; the assertions then read the log back
through the replay decoders: the target is reached without contact, the drive
commands never exceed the env's limits, the heartbeat toggles every tick, and the
path matches the one the same policy drives in ``CarNav-v0`` itself.
"""

import gymnasium as gym
import numpy as np
import pytest

import carnav_env  # noqa: F401 - registers CarNav-v0
from controllers import make_policy
from hw.config import HwConfig
from hw.recorder import RawLogReader, replay


@pytest.fixture(scope="module")
def replayed(emulated_run):
    return replay(emulated_run[2])


@pytest.fixture(scope="module")
def env_path():
    env = gym.make("CarNav-v0", scenario="paper")
    policy = make_policy("potential-field", env.unwrapped.config)
    obs, info = env.reset(seed=0)
    state, path = None, [info["pose"][:2].copy()]
    for k in range(1200):
        a, state = policy.predict(obs, state, np.array([k == 0]), deterministic=True)
        obs, _, term, trunc, info = env.step(a)
        path.append(info["pose"][:2].copy())
        if term or trunc:
            break
    assert info["goal_reached"]
    return np.array(path), info["sim_time"]


def test_cli_emulated_run_reaches_the_target(emulated_run):
    rc, out, raw = emulated_run
    assert rc == 0, out
    assert "reached=True collided=False" in out
    assert "sync_misses=0" in out
    header = RawLogReader(raw).header
    assert header["scenario"] == "paper" and header["emulated"] is True


def test_the_raw_log_replays_through_the_decoders(replayed):
    res = replayed
    ticks = res.ticks
    assert ticks[-1]["goal"] and ticks[-1]["speed"] == 0.0
    assert len(res.scans) >= len(ticks) - 2  # one scan per decision
    assert len(res.nmea_fix) >= len(ticks) - 2 and len(res.imu) > 0
    assert res.stats["lms5xx"].bad_checksums == 0 and res.stats["lost_telegrams"] == 0
    assert res.stats["nmea"].errors == 0 and res.stats["gx3_45"].bad_checksums == 0


def test_commands_stay_within_the_env_limits(replayed):
    ticks = replayed.ticks
    cfg = HwConfig()
    veh, dt, lim = cfg.env.vehicle, cfg.env.dt, cfg.actuators.volt_limit
    active = 0
    for a, b in zip(ticks, ticks[1:], strict=False):
        assert abs(b["steer"] - a["steer"]) <= veh.max_steer_rate * dt + 1e-9
        assert abs(b["speed"]) <= veh.max_speed + 1e-9 and abs(b["steer"]) <= veh.max_steer + 1e-9
        if b["volts"] is not None:
            assert max(abs(v) for v in b["volts"]) <= lim
        assert a["hb"] != b["hb"]  # the watchdog line toggles every tick
        active += b["state"] == "active"
    assert active > 400
    assert max(abs(t["speed"]) for t in ticks) == pytest.approx(veh.max_speed, rel=0.01)


def test_the_hardware_path_drives_like_the_simulator(replayed, env_path):
    path, env_time = env_path
    ticks = replayed.ticks
    hw_path = np.array([t["pose"][:2] for t in ticks if t["pose"] is not None])
    # Every point of the hardware run lies near the env's path and vice versa.
    d = np.linalg.norm(hw_path[:, None, :] - path[None, :, :], axis=2)
    assert d.min(axis=1).max() < 0.5
    assert d.min(axis=0).max() < 0.5
    hw_time = next(t["t"] for t in ticks if t["goal"])
    assert hw_time == pytest.approx(env_time, abs=2.0)
