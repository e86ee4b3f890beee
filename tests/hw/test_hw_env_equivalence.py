"""The env and the vehicle make the same observation and command from the same sensor bytes.

``CarNav-v0`` runs with noisy sensors whose every reading goes over the wire first:
the scan becomes the emulated LMS5xx's SOPAS telegram, the attitude a GX3-45 MIP
AHRS packet, the fix the emulated receiver's NMEA sentences, and the env is handed
back what those bytes decode to, in its own types. The same bytes go into the real
drivers, whose samples the :class:`hw.adapter.RealTimeAdapter` turns into an
observation (its own resampling and conversions, then the shared builder) and a
drive command. Every tick the two observation dicts must be equal bit for bit, the
two policies' actions equal, and the command the adapter writes must be the env's
decoding of that action.
"""

import dataclasses
import math

import gymnasium as gym
import numpy as np
import pytest

import carnav_env  # noqa: F401 - registers CarNav-v0
from carnav_env import sensors
from carnav_env.action import decode_action
from carnav_env.config import (
    CarNavConfig,
    GnssConfig,
    ImuConfig,
    LidarConfig,
    MapObservationConfig,
)
from carnav_env.sensors import Attitude, GnssFix
from controllers import make_policy
from hw.adapter import RealTimeAdapter, SensorHub
from hw.clock import ManualClock
from hw.config import HwConfig, SafetyConfig, ScannerLink, SerialLink
from hw.drivers.gx3_45 import Gx345Driver
from hw.drivers.lms5xx import Lms5xxDriver
from hw.drivers.nmea_gnss import NmeaGnssDriver
from hw.emulators.lms5xx_server import Lms5xxServer, geometry_for
from hw.emulators.nmea_pty import NmeaPty
from hw.protocols import mip, sopas
from hw.protocols.analog import command_to_volts
from hw.protocols.mip import MipStream
from hw.protocols.nmea import GgaFix, NmeaStream
from hw.protocols.sopas import SopasStream
from hw.safety import SafetyState
from hw.types import ActuatorFeedback, Stamp

NOISY = CarNavConfig(
    lidar=LidarConfig(range_noise_std=0.03, dropout_prob=0.02),
    gnss=GnssConfig(noise_std=0.05),
    imu=ImuConfig(noise_std=0.01, yaw_bias=0.02),
)
NOISY_MAP = dataclasses.replace(NOISY, map=MapObservationConfig(size=128))
"""The same with the optional ``map`` / ``map_pose`` observation keys."""
MIN_TICKS = 300


class Wire:
    """Encodes the env's readings as device bytes and hands the env their decoding.

    The bytes of each reading are kept in :attr:`pending` until the harness feeds them
    to the real drivers.
    """

    def __init__(self, config: CarNavConfig, server: Lms5xxServer, receiver: NmeaPty) -> None:
        self.config = config
        self.server = server
        self.receiver = receiver
        self.pending: list[tuple[str, bytes]] = []
        self.t = 0.0
        self.lidar_scan, self.gnss_fix, self.imu_attitude = (
            sensors.lidar_scan,
            sensors.gnss_fix,
            sensors.imu_attitude,
        )

    def scan(self, pose, geometry, cfg, rng=None):
        ranges = self.lidar_scan(pose, geometry, cfg, rng).astype(np.float64)
        ranges[ranges >= cfg.max_range] = np.inf  # no echo, as the scanner sends it
        frame = sopas.encode_scan(self.server.telegram(ranges, self.t), "B")
        self.pending.append(("scan", frame))
        (tel,) = SopasStream("B").feed(frame)
        decoded = sopas.to_laser_scan(tel, Stamp(self.t, 0)).ranges
        return np.where(np.isfinite(decoded), decoded, np.float32(cfg.max_range))

    def fix(self, pose, cfg, state, t, rng=None):
        fix, state = self.gnss_fix(pose, cfg, state, t, rng)
        assert fix.valid  # the config loses no fix: a lost one is the adapter's stop
        self.t = t
        data = self.receiver.sentences(t, fix.lat_deg, fix.lon_deg, fix.h, 0.0, 0.0, 0.0)
        self.pending.append(("gnss", data))
        gga = next(m for m in NmeaStream().feed(data) if isinstance(m, GgaFix))
        return GnssFix(gga.lat, gga.lon, gga.alt_ellipsoid, fix.stamp, True), state

    def attitude(self, pose, cfg, rng=None, roll=0.0, pitch=0.0):
        att = self.imu_attitude(pose, cfg, rng, roll, pitch)
        ticks = int(round(self.t / 16e-6)) % (1 << 32)
        packet = mip.encode_data(
            mip.AhrsData(euler=mip.Euler(att.roll, att.pitch, att.yaw), timestamp=ticks)
        )
        self.pending.append(("imu", packet))
        (pkt,) = MipStream().feed(packet)
        euler = mip.decode_data(pkt).euler
        return Attitude(euler.roll, euler.pitch, euler.yaw)


class EncoderEcho:
    """An actuator backend whose encoders read the env's steering angle and speed."""

    def __init__(self, config: HwConfig, clock: ManualClock) -> None:
        self.config = config
        self.clock = clock
        self.steer = 0.0
        self.speed = 0.0
        self.enabled = False
        self.writes: list[tuple[float, float]] = []

    def enable(self) -> None:
        self.enabled = True

    def disable(self) -> None:
        self.enabled = False

    def write(self, steer: float, speed: float) -> tuple[float, float]:
        self.writes.append((steer, speed))
        return command_to_volts(steer, speed, self.config.actuators)

    def heartbeat(self, level: bool) -> None:
        pass

    def read_feedback(self) -> ActuatorFeedback:
        return ActuatorFeedback(Stamp(self.clock.now(), 0), self.steer, self.speed, self.enabled)

    def close(self) -> None:
        pass


class Recording:
    """A policy that keeps the observation of its latest call."""

    def __init__(self, inner) -> None:
        self.inner = inner
        self.obs = None
        self.calls = 0

    def predict(self, obs, state=None, episode_start=None, deterministic=False):
        self.obs, self.calls = obs, self.calls + 1
        return self.inner.predict(obs, state, episode_start, deterministic)


def assert_same_observation(env_obs: dict, hw_obs: dict, k: int) -> None:
    assert sorted(env_obs) == sorted(hw_obs), k
    for key, a in env_obs.items():
        b = hw_obs[key]
        assert (a.dtype, a.shape) == (b.dtype, b.shape), (k, key)
        assert a.tobytes() == b.tobytes(), (k, key, np.flatnonzero(a.ravel() != b.ravel()))


@pytest.fixture
def devices():
    server = Lms5xxServer(geometry_for(NOISY.lidar))
    receiver = NmeaPty()
    try:
        yield server, receiver
    finally:
        server.close()
        receiver.close()


@pytest.mark.parametrize("config", [NOISY, NOISY_MAP], ids=["default", "map"])
def test_env_and_adapter_agree_bit_for_bit_on_the_same_bytes(devices, monkeypatch, config):
    wire = Wire(config, *devices)
    monkeypatch.setattr(sensors, "lidar_scan", wire.scan)
    monkeypatch.setattr(sensors, "gnss_fix", wire.fix)
    monkeypatch.setattr(sensors, "imu_attitude", wire.attitude)

    env = gym.make("CarNav-v0", scenario="paper", config=config)
    obs, info = env.reset(seed=3)
    layout = env.unwrapped.layout
    # resume_ticks=1: armed on tick 0, driving from tick 1, as the env does from its first step.
    cfg = HwConfig(
        env=config, target=layout.target, bounds=layout.bounds, safety=SafetyConfig(resume_ticks=1)
    )
    clock = ManualClock()
    lms = Lms5xxDriver(ScannerLink(host="127.0.0.1"), clock)
    gx, nmea = Gx345Driver(SerialLink(), clock), NmeaGnssDriver(SerialLink(), clock)
    feed = {"scan": lms.feed, "imu": gx.feed, "gnss": nmea.feed}
    backend = EncoderEcho(cfg, clock)
    hw_policy = Recording(make_policy("potential-field", config))
    adapter = RealTimeAdapter(
        cfg, hw_policy, SensorHub(lms.scans, gx.imu, nmea.fix), backend, clock
    )
    adapter.fsm.start()
    env_policy = make_policy("potential-field", config)
    veh, dt = config.vehicle, config.dt

    fed = dict.fromkeys(feed, 0)

    def tick(info):
        for kind, data in wire.pending:
            feed[kind](data, info["sim_time"])
            fed[kind] += 1
        wire.pending.clear()
        backend.steer, backend.speed = info["steer"], info["speed"]
        clock.set(info["sim_time"])
        return adapter.step()

    assert tick(info).state == SafetyState.ARMED
    obs, _, _, _, info = env.step(np.zeros(2, dtype=np.float32))
    calls, state, ticks, moved, pose_error = hw_policy.calls, None, 0, 0.0, 0.0
    while True:
        prev = adapter.cmd
        rec = tick(info)
        if rec.state != SafetyState.ACTIVE:  # the adapter judged the goal reached
            break
        assert hw_policy.calls == calls + 1 and rec.issues == ()
        calls += 1
        assert_same_observation(obs, hw_policy.obs, ticks)
        action, state = env_policy.predict(obs, state, np.array([ticks == 0]), True)
        assert rec.action == tuple(float(a) for a in action)
        u1, phidot = decode_action(action, veh)
        assert rec.command.speed == u1
        lim = veh.max_steer
        assert rec.command.steer == min(max(prev.steer + phidot * dt, -lim), lim)
        assert backend.writes[-1] == (rec.command.steer, rec.command.speed)
        obs, _, term, trunc, info = env.step(action)
        assert info["speed"] == u1
        ticks += 1
        moved += abs(u1) * dt
        pose_error = max(pose_error, math.dist(info["pose"][:2], info["estimated_pose"][:2]))
        if term or trunc:
            break
    env.close()
    # The whole drive was compared, to the goal, with noise that moved the estimate.
    assert ticks >= MIN_TICKS and moved > 10.0
    assert info["goal_reached"] or rec.goal_reached
    assert pose_error > 0.05
    assert lms.stats.bad_scans == 0 and lms.stats.scans == fed["scan"]
    # With the map keys on, the compared windows held what the laser mapped.
    assert ("map" in obs) == (config.map is not None)
    if config.map is not None:
        assert np.count_nonzero(obs["map"]) > 8 and 0.0 < obs["map_pose"][0] < 64.0
