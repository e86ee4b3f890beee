"""MIP and NMEA codecs: checksum vectors, worked packets, round trips, pynmea2 cross-checks."""

import datetime as dt
import math
import struct

import pynmea2
import pytest
from hw_fixtures import MIP_AHRS_EULER, MIP_CHECKSUM_VECTORS, MIP_NAV_PACKET, NMEA_GGA

from hw.protocols import mip, nmea
from hw.protocols.mip import MipError, MipField, MipPacket, MipStream
from hw.protocols.nmea import NmeaError, NmeaStream
from hw.types import Imu, Stamp

# ------------------------------------------------------------------------- MIP


@pytest.mark.parametrize("packet", MIP_CHECKSUM_VECTORS)
def test_fletcher_matches_the_manual_vectors(packet):
    assert mip.fletcher(packet[:-2]) == packet[-2:]
    assert mip.encode_packet(mip.decode_packet(packet)) == packet


def test_nav_worked_example():
    data = mip.decode_data(mip.decode_packet(MIP_NAV_PACKET))
    assert data.status == mip.NavStatus(2, 2, 0)
    assert data.llh.lat == pytest.approx(41.7056, abs=1e-12)
    assert data.llh.lon == pytest.approx(-86.2353, abs=1e-12)
    assert data.llh.h_ell == 220.5 and data.llh.valid == 1
    assert (data.vel.a, data.vel.b, data.vel.c) == (1.5, -0.25, 0.0)
    assert math.degrees(data.euler.a) == pytest.approx(1.0, abs=1e-6)
    assert math.degrees(data.euler.b) == pytest.approx(-2.0, abs=1e-6)
    assert math.degrees(data.euler.c) == pytest.approx(90.0, abs=1e-5)
    assert mip.encode_data(data) == MIP_NAV_PACKET


def test_ahrs_euler_worked_example():
    data = mip.decode_data(mip.decode_packet(MIP_AHRS_EULER))
    assert data.euler == mip.Euler(0.0, 0.0, pytest.approx(math.pi / 2, abs=1e-7))
    assert mip.encode_data(data) == MIP_AHRS_EULER


def test_field_lengths_match_the_table():
    # §2.4 field lengths (with their 2 header bytes).
    expect = {
        (0x80, 0x04): 14,
        (0x80, 0x0C): 14,
        (0x80, 0x0E): 6,
        (0x81, 0x03): 44,
        (0x81, 0x05): 36,
        (0x81, 0x0B): 8,
        (0x82, 0x01): 28,
        (0x82, 0x02): 16,
        (0x82, 0x05): 16,
        (0x82, 0x10): 8,
    }
    for (dset, desc), flen in expect.items():
        fmt = next(f for d, f, _ in mip._LAYOUT[dset].values() if d == desc)
        assert struct.calcsize(fmt) + 2 == flen


def test_gps_round_trip_and_unknown_fields_are_skipped():
    gps = mip.GpsData(
        llh=mip.GpsLlh(14.0361, 100.7281, 2.5, 27.0, 1.5, 3.0, 0x1F),
        vel=mip.GpsVel(1.0, 2.0, -0.5, 2.25, 2.125, 63.5, 0.125, 2.0, 1),  # float32-exact
        fix=mip.GpsFixInfo(0, 9, 0, 7),
    )
    pkt = mip.decode_packet(mip.encode_data(gps))
    assert mip.decode_data(pkt) == gps
    extra = MipPacket(pkt.descriptor_set, (MipField(0x0D, b"\x01\x02\x03"), *pkt.fields))
    assert mip.decode_data(mip.decode_packet(mip.encode_packet(extra))) == gps


def test_known_field_with_wrong_length_raises():
    pkt = MipPacket(0x80, (MipField(0x0C, b"\x00" * 11),))
    with pytest.raises(MipError, match="expected 12"):
        mip.decode_data(pkt)
    with pytest.raises(MipError, match="not a data set"):
        mip.decode_data(MipPacket(0x0C, ()))


def test_packet_structure_errors():
    good = bytearray(MIP_AHRS_EULER)
    bad_len = bytes(good[:4]) + b"\x01" + bytes(good[5:-2])  # field len 1 < 2
    with pytest.raises(MipError):
        mip.decode_packet(bad_len + mip.fletcher(bad_len))
    with pytest.raises(MipError, match="checksum"):
        mip.decode_packet(bytes(good[:-1]) + b"\x00")
    with pytest.raises(MipError):
        mip.encode_packet(MipPacket(0x80, (MipField(0x01, b"\x00" * 254),)))


def test_stream_splits_resyncs_and_skips_false_sync():
    # A sync pair inside float data must not derail the parser (§2.6).
    ahrs = mip.encode_data(
        mip.AhrsData(euler=mip.Euler(0.0, struct.unpack(">f", b"ue\x00\x00")[0], 1.0))
    )
    assert b"ue" in ahrs[4:-2]
    data = b"\x00\x75" + MIP_NAV_PACKET + MIP_NAV_PACKET[:-1] + b"\x00" + ahrs + MIP_AHRS_EULER
    for cut in (1, 2, 5, 60, 100):
        s = MipStream()
        out = s.feed(data[:cut]) + s.feed(data[cut:])
        assert [p.descriptor_set for p in out] == [0x82, 0x80, 0x80]
        assert s.stats.bad_checksums >= 1


def _framed(descriptor_set: int, payload: bytes) -> bytes:
    head = mip.SYNC + bytes((descriptor_set, len(payload))) + payload
    return head + mip.fletcher(head)


def test_verified_packet_keeps_the_fields_before_an_overlong_last_field():
    # A GPS packet whose checksum passes: LLH and velocity, then an unknown field
    # carrying a complete fake MIP frame in its data, then a last field whose length
    # byte overruns the payload by 6 bytes.
    gps = mip.GpsData(
        llh=mip.GpsLlh(14.0361, 100.7281, 2.5, 27.0, 1.5, 3.0, 0x1F),
        vel=mip.GpsVel(1.0, 2.0, -0.5, 2.25, 2.125, 63.5, 0.125, 2.0, 1),
    )
    good_fields = mip.encode_data(gps)[4:-2]
    fake = mip.encode_data(mip.AhrsData(euler=mip.Euler(0.0, 0.0, 1.0)))
    payload = good_fields + bytes((len(fake) + 2, 0x0D)) + fake + bytes((10, 0x0B, 1, 2))
    packet = _framed(mip.SET_GPS, payload)
    assert mip.fletcher(packet[:-2]) == packet[-2:]
    with pytest.raises(MipError, match="length 10"):
        mip.decode_packet(packet)  # the strict single-frame decoder still refuses it
    for chunk in (1, 7, len(packet) + len(MIP_AHRS_EULER)):
        s = MipStream()
        data = packet + MIP_AHRS_EULER
        out = [p for i in range(0, len(data), chunk) for p in s.feed(data[i : i + chunk])]
        # The verified packet is consumed whole: no fake frame from inside it, no garbage.
        assert [p.descriptor_set for p in out] == [mip.SET_GPS, mip.SET_AHRS]
        assert [f.descriptor for f in out[0].fields] == [0x03, 0x05, 0x0D]
        assert mip.decode_data(out[0]) == gps
        assert mip.decode_data(out[1]).euler.yaw == pytest.approx(math.pi / 2)
        assert (s.stats.bad_fields, s.stats.garbage_bytes, s.stats.bad_checksums) == (1, 0, 0)
        assert s.stats.packets == 2 and "0x0B length 10" in s.stats.last_error


def test_command_builders_and_acks():
    assert mip.decode_packet(mip.get_base_rate("ahrs")) == mip.decode_packet(
        MIP_CHECKSUM_VECTORS[0]
    )
    fmt = mip.decode_packet(mip.message_format("ahrs", [(0x04, 2), (0x0C, 2)]))
    assert fmt.fields == (MipField(0x08, bytes([1, 2, 0x04, 0, 2, 0x0C, 0, 2])),)
    reply = mip.decode_packet(mip.ack(0x0C, 0x08, 0))
    assert mip.acks(reply) == [(0x08, 0)]
    assert mip.decode_packet(mip.stream_enable("nav")).fields[0].data == bytes([1, 3, 1])


def test_imu_ros_orientation_follows_section_2_7():
    # Yaw 90° NED (facing east) is ENU yaw 0: identity orientation.
    q = Imu(Stamp(0, 0), 0.0, 0.0, math.pi / 2).orientation
    assert q == pytest.approx((0.0, 0.0, 0.0, 1.0), abs=1e-12)
    # Facing north (ψ = 0) is ENU yaw +90°.
    q = Imu(Stamp(0, 0), 0.0, 0.0, 0.0).orientation
    assert q == pytest.approx((0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4)))
    assert Imu(Stamp(0, 0), 0.0, 0.0, math.radians(30)).heading_enu == pytest.approx(
        math.radians(60)
    )


# ------------------------------------------------------------------------ NMEA


def test_checksum_of_the_classic_gga():
    body = NMEA_GGA[1 : NMEA_GGA.index("*")]
    assert nmea.checksum(body) == "47"
    fix = nmea.parse_line(NMEA_GGA)
    assert fix.lat == pytest.approx(48 + 7.038 / 60)
    assert fix.lon == pytest.approx(11 + 31.0 / 60)
    assert (fix.quality, fix.num_sats, fix.hdop) == (1, 8, 0.9)
    assert fix.alt_ellipsoid == pytest.approx(545.4 + 46.9)


def test_built_sentences_parse_with_pynmea2_directly():
    t = 12 * 3600 + 35 * 60 + 19.25
    gga = nmea.build_gga(t, -14.0361, -100.7281, 4, 12, 0.7, 27.5, -25.0, talker="GN")
    msg = pynmea2.parse(gga.decode().strip(), check=True)
    assert msg.latitude == pytest.approx(-14.0361, abs=1e-8)
    assert msg.longitude == pytest.approx(-100.7281, abs=1e-8)
    assert msg.gps_qual == 4 and msg.timestamp == dt.time(12, 35, 19, 250000, dt.UTC)
    rmc = nmea.build_rmc(t, dt.date(2026, 12, 12), 14.0, 100.0, True, 2.0, 359.5)
    mr = pynmea2.parse(rmc.decode().strip(), check=True)
    assert mr.status == "A" and mr.datestamp == dt.date(2026, 12, 12)
    assert float(mr.spd_over_grnd) * nmea.KNOT == pytest.approx(2.0, abs=1e-3)


def test_ddmm_carry_never_writes_sixty_minutes():
    line = nmea.build_gga(0, 13.99999999999, 100.0, 1, decimals=4)
    assert b"1400.0000,N" in line


def test_round_trip_through_our_decoder():
    t = 3600.0
    fix = nmea.parse_line(nmea.build_gga(t, 14.0361, 100.7281, 1, 9, 0.9, 30.0, -26.5))
    assert fix.lat == pytest.approx(14.0361, abs=1e-9) and fix.lon == pytest.approx(100.7281)
    assert fix.alt_ellipsoid == pytest.approx(3.5)
    rmc = nmea.parse_line(nmea.build_rmc(t, dt.date(2026, 1, 2), 14.0, 100.0, True, 1.5, 45.0))
    assert rmc.valid and rmc.speed_mps == pytest.approx(1.5, abs=1e-3) and rmc.course_deg == 45.0
    vtg = nmea.parse_line(nmea.build_vtg(10.0, 3.0))
    assert vtg.course_deg == 10.0 and vtg.speed_mps == pytest.approx(3.0, abs=1e-3)
    assert nmea.parse_line(nmea.build_hdt(-10.0)).heading_deg == 350.0


def test_no_fix_maps_to_unknown_not_zero():
    fix = nmea.parse_line(nmea.build_gga(0, math.nan, math.nan, 0))
    assert fix.lat is None and fix.lon is None and not fix.has_fix
    rmc = nmea.parse_line(nmea.build_rmc(0, dt.date(2026, 1, 1), math.nan, math.nan, False))
    assert not rmc.valid and rmc.lat is None


@pytest.mark.parametrize(
    "line",
    [
        NMEA_GGA[:-2] + "48",  # wrong checksum
        NMEA_GGA[: NMEA_GGA.index("*")],  # missing checksum (check=True)
        "$GPZZZ,1,2*" + nmea.checksum("GPZZZ,1,2"),  # unknown type
        "garbage",
        "$GPGGA,123519,4807.038,X,01131.000,E,1,08,0.9,545.4,M,46.9,M,,*"
        + nmea.checksum("GPGGA,123519,4807.038,X,01131.000,E,1,08,0.9,545.4,M,46.9,M,,"),
    ],
)
def test_bad_lines_raise_nmea_error(line):
    with pytest.raises(NmeaError):
        nmea.parse_line(line)


def test_junk_before_dollar_is_cut():
    assert nmea.parse_line("\x00\xffzz" + NMEA_GGA).quality == 1


def test_stream_splits_lines_and_counts_errors():
    data = (NMEA_GGA + "\r\n").encode() + b"$GPGGA,bad*00\r\n" + nmea.build_hdt(12.0)
    for cut in (1, 10, 70, 80):
        s = NmeaStream()
        out = s.feed(data[:cut]) + s.feed(data[cut:])
        assert [type(m).__name__ for m in out] == ["GgaFix", "HdtHeading"]
        assert s.stats.errors == 1


def test_builder_rejects_illegal_fields():
    with pytest.raises(NmeaError):
        nmea.sentence("GP", "HDT", ["1*2", "T"])
