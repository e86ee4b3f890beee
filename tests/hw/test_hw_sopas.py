"""SOPAS CoLa A/B codec: worked examples, round trips, framing and conversion."""

import math
import struct
import time

import numpy as np
import pytest
from hw_fixtures import COLA_A_SCAN, COLA_B_COMMANDS, COLA_B_SCAN
from lms5xx_sequence import CAPTURED_CHECKSUMS, CAPTURED_REPLIES

from hw.protocols import sopas, sopas_codec
from hw.protocols.sopas import (
    Channel,
    Command,
    ScanTelegram,
    SopasError,
    SopasStream,
    decode_frame,
    encode_command,
    encode_scan,
    to_laser_scan,
)
from hw.types import Stamp


def _worked() -> ScanTelegram:
    return ScanTelegram(
        cmd_type="sRA",
        version=1,
        device_number=1,
        serial_number=0x12345678,
        telegram_counter=42,
        scan_counter=43,
        time_since_startup_us=0x100F3A2,
        time_of_transmission_us=0x100F7B0,
        scan_frequency=2500,
        measurement_frequency=360,
        channels16=(Channel("DIST1", 1.0, 0.0, -50000, 5000, (1234, 0, 32767, 40000, 12)),),
        channels8=(Channel("RSSI1", 1.0, 0.0, -50000, 5000, (200, 0, 120, 64, 255)),),
    )


def test_worked_example_decodes_to_the_documented_fields():
    for frame in (COLA_A_SCAN, COLA_B_SCAN):
        assert decode_frame(frame) == _worked()


def test_worked_example_encodes_byte_for_byte():
    assert encode_scan(_worked(), "A") == COLA_A_SCAN
    assert encode_scan(_worked(), "B") == COLA_B_SCAN
    assert len(COLA_B_SCAN) == 134 and COLA_B_SCAN[-1] == 0x09


def test_cola_b_fixed_offsets_match_sick_scan_xd():
    # §1.8: u32 at 38 = t_scan, u32 at 52 = scan frequency, u16 at 60 = encoders,
    # u16 at 62 = 16-bit channels, DIST1 at 64, sample count at 83.
    b = COLA_B_SCAN
    assert struct.unpack_from(">I", b, 38)[0] == 0x100F3A2
    assert struct.unpack_from(">I", b, 52)[0] == 2500
    assert struct.unpack_from(">H", b, 60)[0] == 0
    assert struct.unpack_from(">H", b, 62)[0] == 1
    assert b[64:69] == b"DIST1"
    assert struct.unpack_from(">H", b, 83)[0] == 5


def test_worked_example_to_laser_scan():
    scan = to_laser_scan(decode_frame(COLA_B_SCAN), Stamp(1.0, 0), 0.7, 80.0)
    np.testing.assert_allclose(scan.ranges, [1.234, np.inf, 32.767, 40.0, 0.012], rtol=1e-6)
    assert math.degrees(scan.angle_min) == pytest.approx(-95.0)
    assert math.degrees(scan.angle_increment) == pytest.approx(0.5)
    assert math.degrees(scan.angle_max) == pytest.approx(-93.0)
    assert scan.scan_time == pytest.approx(0.04)
    assert scan.time_increment == pytest.approx(1 / 36000)
    np.testing.assert_array_equal(scan.intensities, [200, 0, 120, 64, 255])
    assert not scan.degraded and scan.telegram_counter == 42


def test_scale_factor_is_always_applied_and_status_marks_degraded():
    tel = ScanTelegram(
        device_status=(1, 0),
        channels16=(Channel("DIST1", 2.0, 0.0, 0, 10000, (40000, 1)),),
    )
    for dialect in "AB":
        scan = to_laser_scan(decode_frame(encode_scan(tel, dialect)), Stamp(0, 0))
        np.testing.assert_allclose(scan.ranges, [80.0, 0.002], rtol=1e-6)
        assert scan.degraded
        assert scan.angle_min == pytest.approx(-math.pi / 2)


def test_all_optional_blocks_round_trip_in_both_dialects():
    tel = ScanTelegram(
        cmd_type="sSN",
        version=0,
        encoders=((123456, 7), (0xFFFFFFFF, 0)),
        channels16=(
            Channel("DIST1", 1.0, 0.0, -50000, 1667, tuple(range(0, 3000, 10))),
            Channel("DIST2", 1.0, 0.0, -50000, 1667, tuple(range(300))),
        ),
        channels8=(Channel("RSSI1", 1.0, 0.0, -50000, 1667, tuple(i % 256 for i in range(300))),),
        position=(1.0, 2.0, 3.0, 0.5, 0.25, -1.0, 1),
        name="SN 18110550",  # a space in the name: must be read by length (§1.5)
        comment="hello world",
        timestamp=(1970, 1, 1, 1, 34, 39, 489000),
        event=("FDIN", 17, 99, -12345),
    )
    for dialect in "AB":
        assert decode_frame(encode_scan(tel, dialect)) == tel


def test_encoders_shift_the_binary_offsets_by_six_each():
    base = ScanTelegram(channels16=(Channel("DIST1", 1.0, 0.0, 0, 10000, (5,)),))
    with_enc = ScanTelegram(
        encoders=((1, 2),), channels16=(Channel("DIST1", 1.0, 0.0, 0, 10000, (5,)),)
    )
    a, b = encode_scan(base, "B"), encode_scan(with_enc, "B")
    assert len(b) - len(a) == 6
    assert b[70:75] == b"DIST1" and a[64:69] == b"DIST1"


def test_command_examples_byte_for_byte():
    for (ctype, name, args), frame in COLA_B_COMMANDS.items():
        assert encode_command(Command(ctype, name, args), "B") == frame
        assert decode_frame(frame) == Command(ctype, name, args)
    assert encode_command(Command("sMN", "SetAccessMode", (3, 0xF4724744)), "A") == (
        b"\x02sMN SetAccessMode 03 F4724744\x03"
    )


def test_replies_without_parameters_accept_trailing_space_or_not():
    with_space = sopas.encode_frame(b"sWA EIHstCola ", "B")
    without = sopas.encode_frame(b"sWA EIHstCola", "B")
    assert decode_frame(with_space) == decode_frame(without) == Command("sWA", "EIHstCola")
    # Our encoder mimics the device: a CoLa B reply keeps the separator space.
    assert encode_command(Command("sWA", "EIHstCola"), "B") == with_space


def test_error_reply_has_no_space_in_cola_b():
    frame = sopas.encode_frame(bytes.fromhex("73 46 41 00 03"), "B")
    cmd = decode_frame(frame)
    assert cmd.is_error and cmd.args == (3,) and cmd.error_text == "unknown variable"
    assert encode_command(Command("sFA", "", (3,)), "B") == frame
    assert decode_frame(encode_command(Command("sFA", "", (12,)), "A")).args == (12,)


def test_signed_start_angle_and_decimal_tokens():
    r = sopas_codec.reader(b"FFFF3CB0 +2500 -50000 7FFFFFFF", "A")
    assert [r.i32(), r.i32(), r.i32(), r.i32()] == [-50000, 2500, -50000, 2**31 - 1]


@pytest.mark.parametrize(
    "payload",
    [
        b"sRA LMDscandata 1 1",  # ends early
        COLA_A_SCAN[1:-1] + b" 0",  # data left over
        COLA_A_SCAN[1:-1].replace(b"DIST1", b"DIST9"),  # bad content
        COLA_A_SCAN[1:-1].replace(b" 9C4 ", b" 0x9C4 "),  # not hex
        COLA_A_SCAN[1:-1].replace(b" 9C4 ", b"  9C4 "),  # empty token
        b"sXX Foo",
        b"sRN",
        b"sAN Run 1FF",  # too big for u8
    ],
)
def test_malformed_cola_a_raises_sopas_error(payload):
    with pytest.raises(SopasError):
        sopas.decode_payload(payload, "A")


def test_malformed_frames_raise_sopas_error():
    bad_xor = COLA_B_SCAN[:-1] + b"\x00"
    long_len = COLA_B_SCAN[:4] + struct.pack(">I", 126) + COLA_B_SCAN[8:]
    for frame in (bad_xor, long_len, b"", b"\x02\x02\x02\x02", b"abc", COLA_B_SCAN[:-5]):
        with pytest.raises(SopasError):
            decode_frame(frame)


def test_stream_reassembles_split_and_concatenated_telegrams():
    data = COLA_B_SCAN + COLA_A_SCAN + b"noise" + COLA_B_SCAN
    for cut in (1, 3, 7, 50, 133, 200):
        s = SopasStream()
        out = s.feed(data[:cut]) + s.feed(data[cut:])
        assert out == [_worked()] * 3
        assert s.stats.garbage_bytes == 5


def test_stream_second_stx_restarts_cola_a_frame():
    s = SopasStream()
    out = s.feed(b"\x02sRA LMDsc" + COLA_A_SCAN)
    assert out == [_worked()]
    assert s.stats.garbage_bytes == len(b"\x02sRA LMDsc")


def test_stream_resyncs_after_bad_checksum():
    s = SopasStream("B")
    out = s.feed(COLA_B_SCAN[:-1] + b"\x00" + COLA_B_SCAN)
    assert out == [_worked()]
    assert s.stats.bad_checksums == 1


@pytest.mark.parametrize("extra", [2, 4, 5, 6])
def test_weak_xor_length_error_is_caught_by_decoding(extra):
    # §1.2: a length too large by 2, 4, 5 or 6 passes the XOR when the next frame follows.
    length = struct.unpack_from(">I", COLA_B_SCAN, 4)[0]
    bad = COLA_B_SCAN[:4] + struct.pack(">I", length + extra) + COLA_B_SCAN[8:]
    total = 8 + length + extra
    glued = bad + COLA_B_SCAN
    assert sopas.xor(glued[8:total]) == glued[total]  # the bad frame does pass the XOR
    s = SopasStream("B")
    assert s.feed(glued + COLA_B_SCAN) == [_worked()] * 2
    assert s.stats.decode_errors == 1


def test_stream_rejects_oversized_length_and_keeps_going():
    bogus = b"\x02\x02\x02\x02" + struct.pack(">I", 10_000_000)
    s = SopasStream()
    assert s.feed(bogus + COLA_B_SCAN) == [_worked()]
    assert s.stats.oversize == 1


def test_scan_geometry_from_ros_angles():
    g = sopas.ScanGeometry.from_ros(-math.pi / 2, math.pi / 180, 181, 80.0)
    assert (g.start_angle, g.step, g.n, g.scale) == (0, 10000, 181, 2.0)
    with pytest.raises(ValueError, match="representable"):
        sopas.ScanGeometry.from_ros(-math.pi / 2, math.pi / 180.3, 181, 80.0)


def test_inconsistent_rssi_channel_is_rejected():
    tel = ScanTelegram(
        channels16=(Channel("DIST1", 1.0, 0.0, 0, 10000, (1, 2)),),
        channels8=(Channel("RSSI1", 1.0, 0.0, 0, 5000, (1, 2)),),
    )
    with pytest.raises(SopasError, match="disagree"):
        to_laser_scan(tel, Stamp(0, 0))


def _full_scan(dialect_seed: int = 0) -> ScanTelegram:
    """A full-resolution LMS5xx scan: 1 141 beams, two echoes, 8-bit remission of each."""
    rng = np.random.default_rng(dialect_seed)
    n, step = 1141, 1667

    def chan(name, lo, hi):
        return Channel(name, 1.0, 0.0, -50000, step, tuple(rng.integers(lo, hi, n).tolist()))

    return ScanTelegram(
        channels16=(chan("DIST1", 4096, 65536), chan("DIST2", 4096, 65536)),
        channels8=(chan("RSSI1", 16, 256), chan("RSSI2", 16, 256)),
    )


def test_cola_a_decoding_is_linear_in_the_number_of_reads():
    tel = _full_scan()
    frame = encode_scan(tel, "A")
    assert len(frame) > 16000
    times = []
    for _ in range(3):
        s = SopasStream("A")
        t0 = time.process_time()
        out = [m for i in range(len(frame)) for m in s.feed(frame[i : i + 1])]
        times.append(time.process_time() - t0)
        assert out == [tel]
        assert (s.stats.frames, s.stats.garbage_bytes, s.stats.bytes_in) == (1, 0, len(frame))
    # One byte per read: the frame in progress is never searched twice. Quadratic
    # rescanning took 17 s here; the budget is about one 25 Hz scan period.
    assert min(times) < 0.050, times


def test_cola_a_one_byte_reads_keep_every_framing_rule():
    # The incremental search must still restart on a second STX and bound the length.
    s = SopasStream("A")
    data = b"\x02sRA LMDsc" + COLA_A_SCAN + b"\x02" + b"A" * (sopas.MAX_COLA_A_LENGTH + 5)
    data += COLA_A_SCAN
    out = [m for i in range(len(data)) for m in s.feed(data[i : i + 1])]
    assert out == [_worked(), _worked()]
    assert s.stats.oversize == 1
    assert s.stats.garbage_bytes == len(b"\x02sRA LMDsc") + sopas.MAX_COLA_A_LENGTH + 6


def test_fast_and_token_by_token_sample_readers_agree():
    for data, width in (
        (b"0 FFFF 1 00A 7 +12 3", 16),
        (b"1 2 FF 0 3", 8),
        (b"1 2 1FF 0 3", 8),  # too big for 8 bit: the slow path reports it
    ):
        fast = sopas_codec.reader(data, "A")
        try:
            got = fast.samples(5, width), fast.pos
        except SopasError as exc:
            got = type(exc)
        slow = sopas_codec.reader(data, "A")
        read = slow.u16 if width == 16 else slow.u8
        try:
            want = tuple(read() for _ in range(5)), slow.pos
        except SopasError as exc:
            want = type(exc)
        assert got == want


@pytest.mark.parametrize("dialect", ["A", "B"])
def test_device_reply_layouts_round_trip(dialect):
    replies = [
        Command("sRA", "SCdevicestate", (1,)),
        Command("sRA", "FirmwareVersion", ("V1.80    ",)),
        Command("sRA", "DeviceIdent", ("LMS511-10100 PRO", "V1.80")),
        Command("sRA", "LocationName", ("SN 18110550",)),
        Command("sRA", "ODoprh", (0x4AB,)),
        Command("sRA", "LMPoutputRange", (1, 1667, -50000, 1850000)),
        Command("sRA", "LMDscandatacfg", (1, 0, 1, 0, 0, 0, 0, 0, 0, 0, 1, 1)),
        Command("sRA", "field010", (0,)),
        Command("sEA", "LIDinputstate", (1,)),
        Command("sAN", "mLMPsetscancfg", (0, 2500, 1, 1667, -50000, 1850000)),
    ]
    for cmd in replies:
        assert decode_frame(encode_command(cmd, dialect)) == cmd


def test_captured_lms511_replies_decode_and_re_encode_byte_for_byte():
    for name, frame in CAPTURED_REPLIES.items():
        assert name not in CAPTURED_CHECKSUMS or frame[-1] == CAPTURED_CHECKSUMS[name]
        msg = decode_frame(frame)
        assert isinstance(msg, Command) and msg.name == name and msg.cmd_type in ("sRA", "sAN")
        assert encode_command(msg, "B") == frame
    assert decode_frame(CAPTURED_REPLIES["FirmwareVersion"]).args == ("V1.80    ",)
    assert decode_frame(CAPTURED_REPLIES["LMPoutputRange"]).args == (1, 1667, -50000, 1850000)
    assert decode_frame(CAPTURED_REPLIES["LIDinputstate"]).args[:2] == (0, 0x0029742D)


def test_lms5xx_modes():
    modes = {(m.hz, m.resolution): m.n for m in sopas.LMS5XX_MODES}
    assert sopas.DEFAULT_MODE == sopas.lms5xx_mode(25, 0.1667)
    assert modes[(25.0, 1667)] == 1141 and modes[(35.0, 2500)] == 761
    assert modes[(50.0, 3333)] == 571 and modes[(75.0, 5000)] == 381
    assert modes[(100.0, 6667)] == 286 and modes[(100.0, 10000)] == 191
    assert (25.0, 1667) in modes and (35.0, 1667) not in modes and (100.0, 5000) not in modes
    assert {hz for hz, _ in modes} == {25.0, 35.0, 50.0, 75.0, 100.0}
    m = sopas.DEFAULT_MODE
    assert m.measurement_frequency == 540  # what the captured LMS511 writes at 25 Hz / 0.1667°
    assert m.beam_angle(m.n - 1) == 1850000
    assert m.geometry(0, m.n - 1) == sopas.ScanGeometry(-50000, 1667, 1141, 1.0)
    assert m.window(-50000, 1850000) == (0, 1140)
    assert m.window(-49000, 0) == (1, 30)  # snapped inward to whole beams
    assert m.geometry(1, 30).start_angle == -48333
    with pytest.raises(ValueError, match="not an LMS5xx scan mode"):
        sopas.lms5xx_mode(20, 1.0)
    with pytest.raises(ValueError, match="must lie in"):
        m.window(-60000, 0)
    with pytest.raises(ValueError, match="no beam"):
        m.window(100, 200)
