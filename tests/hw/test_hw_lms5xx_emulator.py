"""The LMS5xx emulator's device behaviour: scan modes, output range, data content, DIST scale.

And the mapping of the simulator's lidar onto the device's beams: the emulated vehicle
ray-casts every beam of the scanner's mode, and the adapter's resampling hands the
policy exactly the env's own rays.
"""

import math

import numpy as np
import pytest
from sopas_client import Client

from carnav_env.scenarios import make_scenario
from carnav_env.sensors import beam_angles
from hw.clock import ManualClock
from hw.config import HwConfig
from hw.emulators.lms5xx_server import Lms5xxServer, device_lidar
from hw.emulators.vehicle import EmulatedVehicle, EmulationConfig
from hw.observation import resample_scan
from hw.protocols import sopas
from hw.protocols.sopas import Command, ScanTelegram

LOGIN = {"A": b"sMN SetAccessMode 3 F4724744", "B": b"sMN SetAccessMode \x03\xf4\x72\x47\x44"}


def _ask(c: Client, cmd: Command):
    """Send a command encoded by the codec (its layouts are tested against captures)."""
    payload = sopas.encode_command(cmd, c.dialect)
    payload = payload[1:-1] if c.dialect == "A" else payload[8:-1]
    return c.ask(payload)


@pytest.fixture
def server():
    srv = Lms5xxServer(max_range=80.0)
    yield srv
    srv.close()


@pytest.fixture(params=["A", "B"])
def client(request, server):
    c = Client(server.port, request.param)
    assert c.ask(LOGIN[request.param]).args == (1,)
    assert _ask(c, Command("sEN", "LMDscandata", (1,))).args == (1,)
    yield c
    c.close()


def _scan(server, client, ranges, t=1.0) -> ScanTelegram:
    assert server.emit(ranges, t) == 1
    tel = client.next()
    assert isinstance(tel, ScanTelegram)
    return tel


def test_the_output_range_selects_the_beams_sent(server, client):
    ranges = np.arange(1, server.mode.n + 1) * 0.01
    reply = _ask(client, Command("sWN", "LMPoutputRange", (1, 1667, 0, 900000)))
    assert reply == Command("sWA", "LMPoutputRange")
    assert _ask(client, Command("sRN", "LMPoutputRange")).args == (1, 1667, 0, 900000)
    d = _scan(server, client, ranges).channels16[0]
    # 0° … 90° in scanner angles: beams 30 … 570 of the 0.1667° grid from −5°.
    assert (d.start_angle, d.step, len(d.data)) == (0, 1667, 541)
    np.testing.assert_array_equal(np.asarray(d.data) * d.scale, np.rint(ranges[30:571] * 1000))
    # A range between beams is snapped inward to whole beams.
    _ask(client, Command("sWN", "LMPoutputRange", (1, 1667, -49000, 1849000)))
    assert _ask(client, Command("sRN", "LMPoutputRange")).args == (1, 1667, -48333, 1848333)
    assert len(_scan(server, client, ranges).channels16[0].data) == 1139


def test_scan_config_picks_an_lms5xx_mode(server, client):
    reply = _ask(client, Command("sMN", "mLMPsetscancfg", (5000, 1, 5000, -50000, 1850000)))
    assert reply.args == (0, 5000, 1, 5000, -50000, 1850000)
    assert server.mode == sopas.lms5xx_mode(50, 0.5) and server.window == (0, 380)
    assert _ask(client, Command("sRN", "LMPscancfg")).args == (5000, 1, 5000, -50000, 1850000)
    tel = _scan(server, client, np.full(381, 3.0))
    assert (tel.scan_frequency, tel.measurement_frequency) == (5000, 360)
    assert len(tel.channels16[0].data) == 381 and tel.channels16[0].step == 5000
    for args, status in (((2000, 1, 5000, 0, 0), 1), ((3500, 1, 1667, 0, 0), 2)):
        reply = _ask(client, Command("sMN", "mLMPsetscancfg", args))
        assert reply.args == (status, 5000, 1, 5000, -50000, 1850000)  # unchanged
    with pytest.raises(ValueError, match="shape"):
        server.emit(np.full(1141, 3.0), 0.0)


def test_scan_data_config_selects_echoes_remission_time_and_interval(server, client):
    cfg = (0b11, 0, 1, 0, 0, 0, 0, 0, 1, 0, 1, 2)  # echoes 1+2, RSSI, name, time, every 2nd
    assert _ask(client, Command("sWN", "LMDscandatacfg", cfg)).cmd_type == "sWA"
    assert _ask(client, Command("sRN", "LMDscandatacfg")).args == cfg
    ranges = np.full(server.mode.n, 4.0)
    tel = _scan(server, client, ranges)
    assert [c.content for c in tel.channels16] == ["DIST1"]  # FREchoFilter 2: last echo only
    assert [c.content for c in tel.channels8] == ["RSSI1"]
    assert tel.name == server.location and tel.timestamp is not None
    assert server.emit(ranges, 1.04) == 0  # every 2nd scan
    assert _ask(client, Command("sWN", "FREchoFilter", (1,))).cmd_type == "sWA"  # all echoes
    tel = _scan(server, client, ranges, 1.08)
    assert [c.content for c in tel.channels16] == ["DIST1", "DIST2"]
    assert [c.content for c in tel.channels8] == ["RSSI1", "RSSI2"]
    assert set(tel.channels16[1].data) == {0} and set(tel.channels8[1].data) == {0}  # one echo
    assert set(tel.channels16[0].data) == {round(4000 / tel.channels16[0].scale)}


@pytest.mark.parametrize(
    ("max_range", "dist_scale", "scales"),
    [(50.0, None, (1.0, 1.0)), (80.0, None, (1.0, 2.0)), (80.0, 4.0, (4.0, 4.0))],
)
def test_dist_scale_is_one_unless_the_range_needs_more_and_the_parser_applies_it(
    max_range, dist_scale, scales
):
    with Lms5xxServer(max_range=max_range, dist_scale=dist_scale) as srv:
        ranges = np.full(srv.mode.n, 70.0)
        for dialect, scale in zip("AB", scales, strict=True):
            d = srv.telegram(ranges, 0.0, dialect=dialect).channels16[0]
            assert d.scale == scale
            want = 0 if 70000 / scale > 0xFFFF else round(70000 / scale)  # too far: no echo
            assert set(d.data) == {want}


def test_the_device_lidar_casts_every_beam_of_the_mode():
    lid = HwConfig().env.lidar
    for mode in sopas.LMS5XX_MODES:
        cast = device_lidar(mode, lid)
        assert cast.n_beams == mode.n and cast.fov == pytest.approx(math.radians(190))
        ang = np.degrees(beam_angles(cast))
        want = np.array([float(mode.beam_angle(i)) / 1e4 - 90.0 for i in range(mode.n)])
        np.testing.assert_allclose(ang, want, atol=1e-9)
    with pytest.raises(ValueError, match="symmetric"):
        device_lidar(sopas.ScanMode(2500, 10000, 0, 1800000 - 10000), lid)


@pytest.mark.parametrize("dialect", ["A", "B"])
def test_the_adapter_reads_back_the_env_rays_through_the_emulated_scanner(dialect):
    rng = np.random.default_rng(3)
    layout = make_scenario("paper").sample(rng)
    cfg = HwConfig(target=layout.target, bounds=layout.bounds)
    env_lidar = cfg.env.lidar
    with EmulatedVehicle(cfg, layout, ManualClock(), rng, EmulationConfig(dialect=dialect)) as veh:
        veh.start()
        assert veh.scan_hz == 25.0 and veh.server.mode.n == 1141
        veh.advance_to(0.0)
        assert veh.wait_delivered()
        scan = veh.lms.scans.latest()
        assert scan.ranges.shape == (1141,) and scan.scan_time == pytest.approx(0.04)
        assert math.degrees(scan.angle_min) == pytest.approx(-95.0)
        env = veh.plant.scan(env_lidar)  # the env's own 181 rays, same pose
        got = resample_scan(scan, np.asarray(beam_angles(env_lidar)), env_lidar.max_range)
        hits = env < env_lidar.max_range
        assert hits.sum() >= 10
        quantum = veh.server.scale_for(dialect) / 1000
        np.testing.assert_allclose(got[hits], env[hits], atol=quantum / 2 + 1e-6)
        np.testing.assert_array_equal(got[~hits], env_lidar.max_range)
