"""The LMS5xx emulator answers SICK's own driver's initialisation like a real LMS511.

The requests are the ones sick_scan_xd 3.9.0 sends an LMS5xx, byte for byte
(``lms5xx_sequence.SICK_SCAN_XD_INIT``, framed here by hand, not by the codec under
test). Every reply must have the type the driver waits for, the payload a real
LMS5xx sends, and no ``sFA``; in CoLa B, the replies whose values the emulator shares
with the captured LMS511 must equal its bytes exactly.
"""

import numpy as np
import pytest
from lms5xx_sequence import CAPTURED_REPLIES, SICK_SCAN_XD_INIT
from sopas_client import Client

from hw.emulators.lms5xx_server import DeviceInfo, Lms5xxServer
from hw.protocols.sopas import Command, ScanTelegram


@pytest.fixture
def server():
    srv = Lms5xxServer(max_range=80.0)
    yield srv
    srv.close()


def _expected(reply_type: str, name: str):
    """The parameters a real LMS5xx sends in its reply to each request of the sequence."""
    info = DeviceInfo()
    if reply_type == "sWA":
        return ()
    if reply_type == "sEA":
        return (1,)
    if name.startswith("field"):
        return (0,)  # an evaluation field that is not configured
    return {
        "SCdevicestate": (1,),  # ready
        "SetAccessMode": (1,),
        "FirmwareVersion": (info.firmware,),
        "ODoprh": (info.operating_hours,),
        "ODpwrc": (info.power_on_count,),
        "LocationName": (info.location,),
        "LMPoutputRange": (1, 1667, -50000, 1850000),
        "LMDscandatacfg": (1, 0, 1, 0, 0, 0, 0, 0, 0, 0, 1, 1),  # as written
        "LMCstartmeas": (0,),
        "Run": (1,),
    }[name]


SAME_BYTES_AS_CAPTURED = {
    "SetAccessMode",
    "FirmwareVersion",
    "LMPoutputRange",
    "field010",
    "LMDscandatacfg",
    "LMCstartmeas",
    "Run",
}
"""Replies whose values the emulator shares with the captured LMS511."""


@pytest.mark.parametrize("dialect", ["A", "B"])
def test_sick_scan_xd_initialisation_sequence_is_answered_like_a_real_lms511(server, dialect):
    c = Client(server.port, dialect)
    try:
        for request_a, request_b, reply_type in SICK_SCAN_XD_INIT:
            request = request_a if dialect == "A" else request_b
            name = request_a.split(b" ")[1].decode()
            reply = c.ask(request)
            assert isinstance(reply, Command), request
            assert not reply.is_error, f"{request!r} -> sFA {reply.args}"
            assert (reply.cmd_type, reply.name) == (reply_type, name), request
            if name == "LIDinputstate" and reply_type == "sRA":
                version, _counter, *inputs = reply.args[:6]
                assert (version, tuple(inputs), reply.args[6]) == (0, (0, 0, 0, 0), 1)
                assert reply.args[7:10] == (1970, 1, 1)  # a device clock that was never set
            else:
                assert reply.args == _expected(reply_type, name), request
            if dialect == "B" and name in SAME_BYTES_AS_CAPTURED and reply_type in ("sRA", "sAN"):
                assert c.raw == CAPTURED_REPLIES[name], name
            if dialect == "B" and reply_type == "sWA":
                assert c.raw[8:-1] == f"sWA {name} ".encode()  # trailing space, as captured
        assert [e.error for e in server.exchanges] == [0] * len(SICK_SCAN_XD_INIT)
        assert server.subscribed_clients == 1 and server.connections == 1

        # The configured scans: 1 141 beams from -5° at 0.1667°, DIST1 and 8-bit RSSI1
        # (remission on), the time block (time on), the device's integer serial number.
        ranges = np.linspace(0.5, 70.0, server.mode.n)
        ranges[7] = np.inf
        assert server.emit(ranges, 12.5) == 1
        tel = c.next()
        assert isinstance(tel, ScanTelegram) and tel.cmd_type == "sSN"
        assert tel.serial_number == 18110550 and tel.version == 0
        assert (tel.scan_frequency, tel.measurement_frequency) == (2500, 540)
        assert [ch.content for ch in tel.channels16] == ["DIST1"]
        assert [ch.content for ch in tel.channels8] == ["RSSI1"]
        d, r = tel.channels16[0], tel.channels8[0]
        assert (d.start_angle, d.step, len(d.data)) == (-50000, 1667, 1141)
        assert (r.start_angle, r.step, len(r.data)) == (-50000, 1667, 1141)
        assert tel.timestamp == (1970, 1, 1, 0, 0, 12, 500000)
        # CoLa B: scale 2 covers 80 m; CoLa A: scale 1 (its parser ignores the factor).
        scale = 2.0 if dialect == "B" else 1.0
        assert d.scale == scale
        raw = np.asarray(d.data)
        want = np.rint(ranges * 1000 / scale)
        want[~np.isfinite(ranges) | (want > 0xFFFF)] = 0
        np.testing.assert_array_equal(raw, want)
        np.testing.assert_array_equal(np.asarray(r.data), np.where(raw > 0, 200, 0))
    finally:
        c.close()


@pytest.mark.parametrize("dialect", ["A", "B"])
def test_sfa_codes_as_the_device_uses_them(server, dialect):
    c = Client(server.port, dialect)
    try:
        cases = [
            (b"sRN field030", 3),  # the LMS511 has 30 fields: unknown variable
            (b"sRN NoSuchVariable", 3),
            (b"sMN NoSuchMethod", 2),
            (b"sEN NoSuchEvent 1" if dialect == "A" else b"sEN NoSuchEvent \x01", 15),
            (b"sMN LMCstartmeas", 1),  # before login: method access denied
            (b"sWN FREchoFilter 1" if dialect == "A" else b"sWN FREchoFilter \x01", 10),
            (b"sRA SCdevicestate 1" if dialect == "A" else b"sRA SCdevicestate \x01", 12),
            (b"sRN LMDscandata", 4),  # no scan yet
        ]
        for request, code in cases:
            reply = c.ask(request)
            assert reply.is_error and reply.args == (code,), (request, reply)
        login = (
            b"sMN SetAccessMode 3 12345678"
            if dialect == "A"
            else b"sMN SetAccessMode \x03\x12\x34\x56\x78"
        )
        assert c.ask(login).args == (0,)  # wrong password: sAN 0, still logged out
        assert c.ask(cases[4][0]).args == (1,)
        ok = (
            b"sMN SetAccessMode 3 F4724744"
            if dialect == "A"
            else b"sMN SetAccessMode \x03\xf4\x72\x47\x44"
        )
        assert c.ask(ok).args == (1,)
        bad = [
            b"sWN FREchoFilter 7" if dialect == "A" else b"sWN FREchoFilter \x07",  # out of range
            b"sWN LMPoutputRange 1 683 FFFF0000 1C3A90"
            if dialect == "A"
            else b"sWN LMPoutputRange \x00\x01\x00\x00\x06\x83\xff\xff\x00\x00\x00\x1c\x3a\x90",
            b"sWN LMPoutputRange 1 1388 FFFF3CB0 1C3A90"  # step differs from the mode's
            if dialect == "A"
            else b"sWN LMPoutputRange \x00\x01\x00\x00\x13\x88\xff\xff\x3c\xb0\x00\x1c\x3a\x90",
            b"sWN FREchoFilter" if dialect == "A" else b"sWN FREchoFilter",  # missing parameter
            b"sWN ODoprh 5" if dialect == "A" else b"sWN ODoprh \x00\x00\x00\x05",  # read-only
        ]
        codes = [c.ask(req).args for req in bad]
        assert codes == [(5,), (5,), (5,), (5,), (10,)]
        assert c.ask(b"sMN Run").args == (1,)  # Run logs out
        assert c.ask(cases[4][0]).args == (1,)
    finally:
        c.close()
