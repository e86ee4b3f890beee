"""SICK's own LMS5xx driver against the emulated vehicle's scanner (optional).

Skipped unless ``sick_generic_caller`` (sick_scan_xd built without ROS, see the
README) is on ``PATH``. The scanner is the one ``carnav hw --emulate`` builds
(:class:`hw.emulators.vehicle.EmulatedVehicle`, free-running on the wall clock, its
own carnav driver connected too); the car stands still, so every scan shows the same
scene.

* ``sick_generic_caller`` runs for 10 s in each dialect: it must initialise (its whole
  LMS5xx sequence answered, no ``sFA``, one connection: no reconnect loop) and be
  streamed scans at the mode's rate.
* What the driver receives is only visible through sick_scan_xd's C API: when its
  shared library sits next to ``sick_generic_caller`` (``make
  sick_scan_xd_shared_lib`` in the same build folder) and its Python wrapper
  ``sick_scan_api.py`` is found (``$SICK_SCAN_XD_API`` or ``<build>/../python/api``),
  the same driver code runs in-process for 10 s and the received clouds are checked
  against the simulator: rate, range and azimuth of every beam.

CoLa A runs the 0.5° mode: sick_scan_xd's CoLa A parser drops LMS5xx scans of more
than 381 beams (it logs "Data length is outside acceptable range 1-381"), so at
0.1667° it would drop every scan, from a real LMS511 too.
"""

import ctypes
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from lms5xx_sequence import SICK_SCAN_XD_INIT

from carnav_env.scenarios import make_scenario
from hw.clock import MonotonicClock
from hw.config import HwConfig
from hw.emulators.vehicle import EmulatedVehicle, EmulationConfig

CALLER = shutil.which("sick_generic_caller")
pytestmark = pytest.mark.skipif(
    CALLER is None, reason="sick_generic_caller (sick_scan_xd without ROS) is not on PATH"
)
SECONDS = 10.0
RESOLUTION = {"A": 0.5, "B": 0.1667}

LAUNCH = """<?xml version="1.0"?>
<launch>
  <node name="sick_lms_5xx" pkg="sick_scan_xd" type="sick_generic_caller">
    <param name="scanner_type" type="string" value="sick_lms_5xx"/>
    <param name="hostname" type="string" value="127.0.0.1"/>
    <param name="port" type="string" value="{port}"/>
    <param name="use_binary_protocol" type="bool" value="{binary}"/>
    <param name="min_ang" type="double" value="-1.658062789"/>
    <param name="max_ang" type="double" value="1.658062789"/>
    <param name="intensity" type="bool" value="true"/>
    <param name="intensity_resolution_16bit" type="bool" value="false"/>
    <param name="filter_echos" type="int" value="2"/>
    <param name="range_min" type="double" value="0.05"/>
    <param name="range_max" type="double" value="100.0"/>
    <param name="activate_lferec" type="bool" value="true"/>
    <param name="activate_lidoutputstate" type="bool" value="true"/>
    <param name="activate_lidinputstate" type="bool" value="true"/>
  </node>
</launch>
"""
"""A launch file with sick_scan_xd's LMS5xx launch defaults that matter here."""


def _vehicle(dialect: str) -> EmulatedVehicle:
    rng = np.random.default_rng(0)
    layout = make_scenario("paper").sample(rng)
    cfg = HwConfig(target=layout.target, bounds=layout.bounds)
    emu = EmulationConfig(scan_resolution=RESOLUTION[dialect])
    return EmulatedVehicle(cfg, layout, MonotonicClock(), rng, emu)


def _launch(tmp_path: Path, port: int, dialect: str) -> Path:
    path = tmp_path / f"lms5xx_{dialect}.launch"
    path.write_text(LAUNCH.format(port=port, binary="true" if dialect == "B" else "false"))
    return path


def _assert_initialised(veh: EmulatedVehicle) -> None:
    srv = veh.server
    assert [e for e in srv.exchanges if e.error] == []  # no sFA to anyone
    asked = [e.request for e in srv.exchanges]
    for request_a, _b, _reply in SICK_SCAN_XD_INIT:
        assert " ".join(request_a.decode().split()[:2]) in asked
    assert srv.connections == 2  # carnav's driver and sick_scan_xd, once each


@pytest.mark.parametrize("dialect", ["A", "B"])
def test_sick_generic_caller_initialises_and_is_streamed_at_the_scan_rate(tmp_path, dialect):
    with _vehicle(dialect) as veh:
        veh.start()
        veh.start_free_running()
        log = tmp_path / f"sick_generic_caller_{dialect}.log"
        with log.open("w") as out:
            proc = subprocess.Popen(
                [CALLER, str(_launch(tmp_path, veh.server.port, dialect))],
                stdout=out,
                stderr=subprocess.STDOUT,
                cwd=tmp_path,
            )
            try:
                deadline = time.monotonic() + 30.0
                while veh.server.subscribed_clients < 2 and time.monotonic() < deadline:
                    assert proc.poll() is None, log.read_text()[-2000:]
                    time.sleep(0.05)
                assert veh.server.subscribed_clients == 2, log.read_text()[-2000:]
                before = veh.server.sent_per_client[1]
                time.sleep(SECONDS)
                sent = veh.server.sent_per_client[1] - before
                _assert_initialised(veh)
            finally:
                proc.send_signal(signal.SIGINT)
                try:
                    proc.wait(5)
                except subprocess.TimeoutExpired:  # 3.9.0 may hang after "exit" on SIGINT
                    proc.kill()
                    proc.wait(5)
        text = log.read_text()
        assert "Sopas answer mismatch" not in text and "no lidar response" not in text
        rate = sent / SECONDS
        assert rate == pytest.approx(veh.scan_hz, rel=0.1), rate


def _api():
    """sick_scan_xd's shared library and Python API, when they can be found."""
    build = Path(os.path.realpath(CALLER)).parent
    lib = build / "libsick_scan_xd_shared_lib.so"
    api = Path(os.environ.get("SICK_SCAN_XD_API", build.parent / "python" / "api"))
    if not (lib.exists() and (api / "sick_scan_api.py").exists()):
        pytest.skip(f"sick_scan_xd API not found ({lib}, {api}/sick_scan_api.py)")
    sys.path.insert(0, str(api))
    import sick_scan_api  # noqa: PLC0415 - optional, found at run time

    return sick_scan_api, lib


@pytest.mark.parametrize("dialect", ["A", "B"])
def test_sick_scan_xd_receives_the_simulator_ranges_at_the_scan_rate(tmp_path, dialect):
    api, lib_path = _api()
    clouds = []

    def on_cloud(_handle, msg_ptr):
        m = msg_ptr.contents
        fields = {
            m.fields.buffer[i].name.decode(): m.fields.buffer[i].offset
            for i in range(m.fields.size)
        }
        raw = np.frombuffer(ctypes.string_at(m.data.buffer, m.data.size), np.uint8)
        pts = raw.reshape(m.width * m.height, m.point_step)

        def col(name):
            return pts[:, fields[name] : fields[name] + 4].copy().view(np.float32).ravel()

        clouds.append((time.monotonic(), col("range"), col("azimuth")))

    with _vehicle(dialect) as veh:
        veh.start()
        veh.start_free_running()
        mode = veh.server.mode
        truth = veh.plant.scan(veh.scan_lidar()).astype(np.float64)  # the car stands still
        lib = api.SickScanApiLoadLibrary([str(lib_path.parent) + "/"], lib_path.name)
        handle = api.SickScanApiCreate(lib)
        callback = api.SickScanPointCloudMsgCallback(on_cloud)
        api.SickScanApiRegisterPolarPointCloudMsg(lib, handle, callback)
        launch = _launch(tmp_path, veh.server.port, dialect)
        try:
            # The API's argument parser needs at least one "tag:=value" after the file.
            args = f"{launch} hostname:=127.0.0.1 port:={veh.server.port}"
            api.SickScanApiInitByLaunchfile(lib, handle, args)
            time.sleep(SECONDS)
        finally:
            api.SickScanApiDeregisterPolarPointCloudMsg(lib, handle, callback)
            api.SickScanApiClose(lib, handle)
            api.SickScanApiRelease(lib, handle)
        _assert_initialised(veh)
        scale = veh.server.scale_for(dialect)
    stamps = np.array([c[0] for c in clouds])
    steady = stamps[stamps > stamps[0] + 1.0]
    rate = (len(steady) - 1) / (steady[-1] - steady[0])
    assert rate == pytest.approx(mode.hz, rel=0.05)
    hits = truth < HwConfig().env.lidar.max_range
    assert hits.sum() >= 10
    want_az = np.radians([float(mode.beam_angle(i)) / 1e4 - 90.0 for i in range(mode.n)])
    # sick_scan_xd steps azimuths by the telegram's rounded step (1667 for 1/6°): the
    # last of 1 141 beams lands 0.038° off, as it does with a real LMS511.
    az_tol = math.radians((mode.n - 1) * abs(mode.resolution - float(mode.exact_step)) / 1e4)
    for _, ranges, azimuth in clouds[3:]:
        assert ranges.shape == (mode.n,)
        np.testing.assert_allclose(ranges[hits], truth[hits], atol=scale / 2000 + 1e-5)
        assert np.all(ranges[~hits] == 0)  # no echo
        np.testing.assert_allclose(azimuth, want_az, atol=az_tol + 1e-5)
