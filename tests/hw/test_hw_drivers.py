"""Drivers against the protocol emulators, over 127.0.0.1 and ptys only, with timeouts."""

import math
import time

import numpy as np
import pytest

from hw.clock import ManualClock
from hw.config import ScannerLink, SerialLink
from hw.drivers.gx3_45 import Gx345Driver
from hw.drivers.lms5xx import Lms5xxDriver
from hw.drivers.nmea_gnss import NmeaGnssDriver
from hw.emulators.gx3_45_pty import Gx345Pty, InsValues
from hw.emulators.lms5xx_server import Lms5xxServer, check_loopback
from hw.emulators.nmea_pty import NmeaPty
from hw.protocols import mip
from hw.protocols.sopas import ScanGeometry
from hw.recorder import RawLogWriter, replay
from hw.types import FIX, NO_FIX

GEOM = ScanGeometry(start_angle=0, step=10000, n=181, scale=2.0)
WAIT = 5.0


def wait_until(pred, timeout=WAIT):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(0.002)
    return pred()


@pytest.fixture
def server():
    srv = Lms5xxServer(GEOM, scan_hz=25.0)
    yield srv
    srv.close()


def _driver(srv, dialect="B"):
    link = ScannerLink(
        host="127.0.0.1",
        port=srv.port,
        dialect=dialect,
        backoff_initial=0.02,
        backoff_max=0.1,
        recv_timeout=5.0,
    )
    return Lms5xxDriver(link, ManualClock())


def test_emulators_refuse_non_loopback_addresses():
    for host in ("0.0.0.0", "192.168.0.1", "example.com"):
        with pytest.raises(ValueError, match="loopback"):
            check_loopback(host)
    check_loopback("127.0.0.1")
    check_loopback("::1")


@pytest.mark.parametrize("dialect", ["A", "B"])
def test_scanner_login_subscribe_and_decode(server, dialect):
    drv = _driver(server, dialect).start()
    try:
        assert drv.connected.wait(WAIT)
        assert wait_until(lambda: server.subscribed_clients == 1)
        ranges = np.linspace(0.5, 70.0, 181)
        ranges[10] = np.inf  # no echo
        assert server.emit(ranges, 12.345678) == 1
        assert drv.scans.wait_for_count(1, WAIT)
        scan = drv.scans.latest()
        expect = np.where(np.isfinite(ranges), np.rint(ranges * 500) / 500, np.inf)
        np.testing.assert_allclose(scan.ranges, expect, rtol=1e-6)  # 2 mm steps (scale 2)
        assert scan.angle_min == pytest.approx(-math.pi / 2)
        assert scan.angle_increment == pytest.approx(math.radians(1.0))
        assert scan.stamp.device_time == pytest.approx(12.345678)
        assert scan.scan_time == pytest.approx(0.04)
    finally:
        drv.stop()


def test_scanner_server_disconnect_reconnects_and_resubscribes(server):
    drv = _driver(server).start()
    try:
        assert drv.connected.wait(WAIT) and wait_until(lambda: server.subscribed_clients == 1)
        server.emit(np.full(181, 5.0), 1.0)
        assert drv.scans.wait_for_count(1, WAIT)
        server.refuse = True
        server.drop_clients()
        assert wait_until(lambda: not drv.connected.is_set())
        assert wait_until(lambda: drv.stats.connects >= 3)  # attempts, refused by the scanner
        assert server.subscribed_clients == 0 and not drv.connected.is_set()
        server.refuse = False
        assert wait_until(lambda: server.subscribed_clients == 1)
        server.emit(np.full(181, 6.0), 2.0)
        assert drv.scans.wait_for_count(2, WAIT)
        assert drv.scans.latest().ranges[0] == pytest.approx(6.0)
        assert drv.stats.disconnects >= 2
    finally:
        drv.stop()


def test_corrupted_telegram_is_counted_and_dropped_and_gaps_are_lost_telegrams(server):
    drv = _driver(server).start()
    try:
        assert drv.connected.wait(WAIT) and wait_until(lambda: server.subscribed_clients == 1)
        server.emit(np.full(181, 1.0), 0.0)
        server.corrupt_next(1)
        server.emit(np.full(181, 2.0), 0.04)
        server.emit(np.full(181, 3.0), 0.08)
        assert drv.scans.wait_for_count(2, WAIT)
        assert wait_until(lambda: drv.stream_stats.bad_checksums == 1)
        assert drv.scans.latest().ranges[0] == pytest.approx(3.0)
        assert drv.stats.lost_telegrams == 1  # the counter skipped the corrupted one
    finally:
        drv.stop()


def test_scanner_answers_unknown_commands_with_sfa(server):
    import socket

    from hw.protocols import sopas

    with socket.create_connection(("127.0.0.1", server.port), timeout=WAIT) as s:
        s.sendall(sopas.encode_command(sopas.Command("sRN", "LMDscandata"), "A"))
        s.sendall(sopas.encode_frame(b"sMN NoSuchMethod", "A"))
        stream = sopas.SopasStream("A")
        got = []
        deadline = time.monotonic() + WAIT
        while len(got) < 2 and time.monotonic() < deadline:
            got += stream.feed(s.recv(4096))
        assert got[0].is_error and got[0].args == (4,)  # no scan yet: local condition failed
        assert got[1].is_error and got[1].error_text == "unknown method"


def test_raw_bytes_replay_through_the_same_decoder(server, tmp_path):
    path = tmp_path / "scan.raw"
    with RawLogWriter(path, {"test": True}) as raw:
        link = ScannerLink(
            host="127.0.0.1", port=server.port, backoff_initial=0.02, recv_timeout=5.0
        )
        drv = Lms5xxDriver(link, ManualClock(), raw).start()
        try:
            assert drv.connected.wait(WAIT) and wait_until(lambda: server.subscribed_clients == 1)
            rng = np.random.default_rng(1)
            live = []
            for i in range(5):
                server.emit(rng.uniform(0.5, 60, 181), 0.05 * i)
                assert drv.scans.wait_for_count(i + 1, WAIT)
                live.append(drv.scans.latest())
        finally:
            drv.stop()
    res = replay(path)
    assert len(res.scans) == 5
    for a, b in zip(live, res.scans, strict=True):
        np.testing.assert_array_equal(a.ranges, b.ranges)
        assert a.telegram_counter == b.telegram_counter


def _ins(t=0.5, lost=False):
    return InsValues(t, 0.01, -0.02, 1.0, 14.0361, 100.7281, 2.5, (1.0, 0.5, 0.0), 0.1)


def test_gx3_45_handshake_then_stream():
    with Gx345Pty(rates={"ahrs": 100, "nav": 100, "gps": 4}) as dev:
        drv = Gx345Driver(
            SerialLink(port=dev.path, reply_timeout=WAIT),
            ManualClock(),
            rates={"ahrs": 50, "nav": 25, "gps": 4},
        ).start()
        try:
            assert drv.connected.wait(WAIT), drv.last_error
            expected = [(0x01, 0x02), (0x01, 0x01)]
            for kind in ("ahrs", "gps", "nav"):
                expected += [(0x0C, mip.CMD_BASE_RATE[kind]), (0x0C, mip.CMD_FORMAT[kind])]
            expected += [(0x0C, 0x11)] * 3 + [(0x01, 0x06)]
            assert dev.commands_seen == expected
            assert drv.base_rates == {"ahrs": 100, "gps": 4, "nav": 100}
            assert dev.decimation == {"ahrs": 2, "gps": 1, "nav": 4}
            assert dev.streaming
            assert set(dev.poll(_ins())) == {"ahrs", "gps", "nav"}
            assert drv.imu.wait_for_count(1, WAIT) and drv.nav_fix.wait_for_count(1, WAIT)
            assert drv.gps_fix.wait_for_count(1, WAIT)
            imu = drv.imu.latest()
            assert (imu.roll, imu.pitch, imu.yaw) == pytest.approx((0.01, -0.02, 1.0))
            assert imu.angular_velocity == pytest.approx((0.0, 0.0, -0.1))  # FRD -> FLU
            assert imu.linear_acceleration == pytest.approx((0.0, 0.0, 9.80665))
            assert imu.stamp.device_time == pytest.approx(0.5, abs=16e-6)
            fix = drv.gps_fix.latest()
            assert fix.status == FIX and (fix.latitude, fix.longitude) == (14.0361, 100.7281)
            assert drv.nav_fix.latest().has_fix and drv.ins.latest().valid
            dev.fix_lost = True
            assert dev.poll(_ins(0.75))
            assert wait_until(lambda: not drv.gps_fix.latest().has_fix)
            assert wait_until(lambda: not drv.nav_fix.latest().has_fix)
            assert drv.gps_fix.latest().status == NO_FIX
        finally:
            drv.stop()


def test_gx3_45_checksum_error_is_counted_and_dropped():
    with Gx345Pty() as dev:
        drv = Gx345Driver(SerialLink(port=dev.path, configure=False), ManualClock()).start()
        try:
            assert drv.connected.wait(WAIT)
            dev.corrupt_next(1)
            dev.emit_ahrs(_ins(0.1))
            dev.emit_ahrs(_ins(0.2))
            assert drv.imu.wait_for_count(1, WAIT)
            assert wait_until(lambda: drv.stream_stats.bad_checksums >= 1)
            assert drv.imu.latest().stamp.device_time == pytest.approx(0.2, abs=1e-4)
            assert drv.imu.count == 1
        finally:
            drv.stop()


def test_gx3_45_nack_fails_the_handshake_and_retries():
    with Gx345Pty() as dev:
        dev.base_rates["gps"] = 0  # a reply without a usable rate
        drv = Gx345Driver(
            SerialLink(port=dev.path, reply_timeout=1.0, reopen_backoff=0.05), ManualClock()
        ).start()
        try:
            assert wait_until(lambda: drv.open_errors >= 2)
            assert "base rate" in drv.last_error and not drv.connected.is_set()
        finally:
            drv.stop()


def test_nmea_fix_altitude_and_fix_loss():
    with NmeaPty(rate_hz=10.0, geoid_sep=-26.5) as dev:
        drv = NmeaGnssDriver(SerialLink(port=dev.path), ManualClock()).start()
        try:
            assert drv.connected.wait(WAIT)
            assert dev.poll(1.0, 14.0361, 100.7281, 2.5, 1.2, 30.0, 31.0)
            assert drv.fix.wait_for_count(1, WAIT) and drv.heading.wait_for_count(1, WAIT)
            fix = drv.fix.latest()
            assert fix.has_fix and fix.altitude == pytest.approx(2.5)  # MSL + geoid separation
            assert fix.latitude == pytest.approx(14.0361, abs=1e-8)
            assert fix.stamp.device_time == pytest.approx(3 * 3600 + 1.0)
            assert drv.velocity.latest().speed == pytest.approx(1.2, abs=1e-3)
            assert drv.heading.latest().heading_deg == 31.0
            dev.fix_lost = True
            assert dev.poll(1.1, 14.0361, 100.7281, 2.5)
            assert drv.fix.wait_for_count(3, WAIT)  # GGA quality 0 and RMC 'V'
            assert not drv.fix.latest().has_fix and math.isnan(drv.fix.latest().latitude)
        finally:
            drv.stop()
