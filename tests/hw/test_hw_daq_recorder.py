"""NI-DAQmx detection and backend wiring, the raw log format, replay into rerun."""

import math
import struct
import sys
import types

import numpy as np
import pytest

from hw.clock import ManualClock
from hw.config import ActuatorConfig
from hw.drivers import daq_analog
from hw.drivers.actuators import BackendUnavailable, make_backend
from hw.recorder import RawLogError, RawLogReader, RawLogWriter


def test_probe_reports_a_missing_ni_runtime_clearly():
    ok, reason = daq_analog.probe_daqmx()
    if ok:  # pragma: no cover - only on a machine with the NI driver
        pytest.skip("NI-DAQmx runtime present")
    assert "NI-DAQmx" in reason or "nidaqmx" in reason


def test_factory_refuses_the_real_backend_without_the_runtime(monkeypatch):
    monkeypatch.setattr(
        daq_analog, "probe_daqmx", lambda: (False, "NI-DAQmx runtime not installed")
    )
    with pytest.raises(BackendUnavailable, match="runtime not installed.*--emulate"):
        make_backend(ActuatorConfig(backend="daqmx"), ManualClock())
    with pytest.raises(BackendUnavailable, match="only exists in emulation"):
        make_backend(ActuatorConfig(backend="fake"), ManualClock())


def _fake_nidaqmx(monkeypatch):
    """A stand-in nidaqmx module that records what the backend does."""
    log = []

    class Chans:
        def __init__(self, task):
            self.task = task

        def add_ao_voltage_chan(self, name, min_val, max_val):
            log.append(("ao_chan", self.task.name, name, min_val, max_val))

        def add_ci_ang_encoder_chan(self, name, **kw):
            log.append(("ci_chan", self.task.name, name, kw["pulses_per_rev"]))

        def add_do_chan(self, name, line_grouping):
            log.append(("do_chan", self.task.name, name))

    class Task:
        reading = {}

        def __init__(self, name):
            self.name = name
            self.ao_channels = self.ci_channels = self.do_channels = Chans(self)

        def write(self, data, auto_start=False):
            log.append(("write", self.name, list(data)))

        def read(self):
            return Task.reading.get(self.name, 0.0)

        def start(self):
            pass

        def close(self):
            log.append(("close", self.name))

    consts = types.SimpleNamespace(
        AngleUnits=types.SimpleNamespace(DEGREES="deg"),
        EncoderType=types.SimpleNamespace(X_4="x4"),
        LineGrouping=types.SimpleNamespace(CHAN_PER_LINE="cpl"),
    )
    mod = types.ModuleType("nidaqmx")
    mod.Task = Task
    mod.constants = consts
    monkeypatch.setitem(sys.modules, "nidaqmx", mod)
    monkeypatch.setitem(sys.modules, "nidaqmx.constants", consts)
    return log, Task


def test_daqmx_backend_channels_volts_and_safe_close(monkeypatch):
    log, task = _fake_nidaqmx(monkeypatch)
    cfg = ActuatorConfig(device="Dev3")
    clock = ManualClock()
    b = daq_analog.DaqmxBackend(cfg, clock)
    assert ("ao_chan", "carnav_ao", "Dev3/ao0", -10.0, 10.0) in log
    assert ("ao_chan", "carnav_ao", "Dev3/ao1", -10.0, 10.0) in log
    assert ("ci_chan", "carnav_ctr0", "Dev3/ctr0", 2000) in log
    assert ("do_chan", "carnav_do", "Dev3/port0/line0:1") in log
    assert log[-2:] == [("write", "carnav_ao", [0.0, 0.0]), ("write", "carnav_do", [False, False])]
    b.enable()
    vs, vd = b.write(math.radians(20), 1.5)
    assert log[-1] == ("write", "carnav_ao", [vs, vd])
    assert vs == pytest.approx(5.0)
    b.heartbeat(True)
    assert log[-1] == ("write", "carnav_do", [True, True])
    # Steering: 10 motor revolutions per rad -> 3600 deg per rad.
    task.reading = {"carnav_ctr0": 3600.0 * 0.2, "carnav_ctr1": 0.0}
    fb = b.read_feedback()
    assert fb.steering_angle == pytest.approx(0.2) and fb.enabled
    b.close()
    assert ("write", "carnav_ao", [0.0, 0.0]) in log[-7:]
    assert ("write", "carnav_do", [False, True]) in log[-7:]
    assert sum(1 for e in log if e[0] == "close") == 4


def test_raw_log_round_trip_and_truncation(tmp_path):
    path = tmp_path / "x.raw"
    with RawLogWriter(path, {"note": "hi"}) as w:
        w("lms5xx", 0.5, b"\x02abc\x03")
        w("nmea", 0.75, b"$GP")
        w("lms5xx", 1.0, b"")
    r = RawLogReader(path)
    assert r.header["note"] == "hi"
    recs = [(x.channel, x.host_time, x.data) for x in r]
    assert recs == [("lms5xx", 0.5, b"\x02abc\x03"), ("nmea", 0.75, b"$GP"), ("lms5xx", 1.0, b"")]
    data = path.read_bytes()
    path.write_bytes(data[:-3])  # a crash mid-record
    r = RawLogReader(path)
    assert [x.data for x in r] == [b"\x02abc\x03", b"$GP"] and r.truncated
    bad = tmp_path / "bad.raw"
    bad.write_bytes(b"nope" + struct.pack("<I", 0))
    with pytest.raises(RawLogError):
        RawLogReader(bad)


def test_replay_into_rerun(emulated_run, tmp_path):
    """The end-to-end run's raw log, replayed into an .rrd through the perception."""
    from rerun.chunk import RrdReader

    from carnav_env.scenarios import make_scenario
    from carnav_env.viz import open_recorder
    from hw.config import HwConfig
    from hw.recorder import replay_to_rerun

    layout = make_scenario("paper").sample(np.random.default_rng(0))
    cfg = HwConfig(target=layout.target, bounds=layout.bounds)
    rrd = tmp_path / "replay.rrd"
    with open_recorder(rrd) as rec:
        n = replay_to_rerun(emulated_run[2], rec, cfg, layout)
    assert n >= 500  # one step per scan of the ~30 s run
    rows = {}
    for ch in RrdReader(str(rrd)).stream().to_chunks():
        rows[ch.entity_path] = rows.get(ch.entity_path, 0) + ch.num_rows
    assert rows.get("/world/lidar/hits", 0) >= n
    assert rows.get("/world/estimate", 0) >= n


def test_cli_vehicle_mode_refuses_without_ni_daqmx_before_touching_any_device(monkeypatch, capsys):
    import socket

    from benchmarks.cli import main

    monkeypatch.setattr(
        daq_analog, "probe_daqmx", lambda: (False, "NI-DAQmx runtime not installed")
    )

    def no_network(*a, **kw):  # the scanner's factory address must never be contacted
        raise AssertionError("a socket was opened")

    monkeypatch.setattr(socket, "create_connection", no_network)
    assert main(["hw", "--policy", "potential-field", "--max-time", "0.1"]) == 2
    assert "NI-DAQmx runtime not installed" in capsys.readouterr().err


def test_hw_config_loads_from_toml(tmp_path):
    from hw.config import load_hw_config

    p = tmp_path / "vehicle.toml"
    p.write_text(
        'position_source = "mip-nav"\ntarget = [10.0, 20.0]\n'
        '[scanner]\nhost = "10.0.0.7"\nport = 2111\ndialect = "A"\n'
        '[safety]\ngnss_loss = "degrade"\nscan_max_age = 0.12\n'
        "[env.vehicle]\nmax_speed = 1.5\n"
    )
    cfg = load_hw_config(p)
    assert (cfg.scanner.host, cfg.scanner.port, cfg.scanner.dialect) == ("10.0.0.7", 2111, "A")
    assert cfg.safety.gnss_loss == "degrade" and cfg.safety.scan_max_age == 0.12
    assert cfg.env.vehicle.max_speed == 1.5 and cfg.target == (10.0, 20.0)
    p.write_text('[scanner]\nhots = "x"\n')
    with pytest.raises(ValueError, match="hots"):
        load_hw_config(p)
