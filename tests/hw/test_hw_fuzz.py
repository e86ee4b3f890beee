"""Hypothesis fuzzing of every decoder: random and mutated telegrams.

Each decoder may only return a value or raise its codec's documented error; each
stream reassembler may never raise and must recover every frame that is not
touched by injected garbage. Bounded: 200 examples each, 1 s deadline per example.
"""

import datetime as dt
import math

from hw_fixtures import COLA_A_SCAN, COLA_B_SCAN, MIP_AHRS_EULER, MIP_NAV_PACKET, NMEA_GGA
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hw.protocols import mip, nmea, sopas
from hw.protocols.mip import MipError
from hw.protocols.nmea import NmeaError
from hw.protocols.sopas import Channel, ScanTelegram, SopasError

FUZZ = settings(
    max_examples=200,
    deadline=1000,
    suppress_health_check=[HealthCheck.too_slow],
    database=None,
)


@st.composite
def mutated(draw, seeds):
    """A seed telegram with random flips, inserts, deletes and truncation."""
    data = bytearray(draw(st.sampled_from(seeds)))
    for _ in range(draw(st.integers(0, 6))):
        op = draw(st.sampled_from(["flip", "insert", "delete", "set"]))
        if not data:
            break
        i = draw(st.integers(0, len(data) - 1))
        if op == "flip":
            data[i] ^= 1 << draw(st.integers(0, 7))
        elif op == "insert":
            data.insert(i, draw(st.integers(0, 255)))
        elif op == "delete":
            del data[i]
        else:
            data[i] = draw(st.sampled_from([0x00, 0x02, 0x03, 0x20, 0x75, 0x65, 0xFF, 0x2A]))
    if draw(st.booleans()):
        data = data[: draw(st.integers(0, len(data)))]
    return bytes(data)


@st.composite
def scans(draw):
    n = draw(st.integers(0, 40))
    start = draw(st.integers(-(2**31), 2**31 - 1))
    step = draw(st.integers(0, 0xFFFF))
    dist = Channel(
        "DIST1",
        1.0,
        0.0,
        start,
        step,
        tuple(draw(st.lists(st.integers(0, 0xFFFF), min_size=n, max_size=n))),
    )
    rssi = Channel(
        "RSSI1",
        1.0,
        0.0,
        start,
        step,
        tuple(draw(st.lists(st.integers(0, 255), min_size=n, max_size=n))),
    )
    text = st.text(st.characters(min_codepoint=0x20, max_codepoint=0x7E), max_size=20)
    return ScanTelegram(
        cmd_type=draw(st.sampled_from(["sRA", "sSN"])),
        version=draw(st.integers(0, 0xFFFF)),
        serial_number=draw(st.integers(0, 2**32 - 1)),
        device_status=(draw(st.integers(0, 255)), draw(st.integers(0, 255))),
        telegram_counter=draw(st.integers(0, 0xFFFF)),
        time_since_startup_us=draw(st.integers(0, 2**32 - 1)),
        encoders=tuple(
            draw(st.lists(st.tuples(st.integers(0, 2**32 - 1), st.integers(0, 0xFFFF)), max_size=2))
        ),
        channels16=(dist,),
        channels8=(rssi,) if draw(st.booleans()) else (),
        name=draw(st.none() | text),
        comment=draw(st.none() | text),
        timestamp=draw(st.none() | st.just((2026, 12, 12, 8, 30, 1, 999999))),
    )


SOPAS_SEEDS = [COLA_A_SCAN, COLA_B_SCAN] + [
    sopas.encode_command(sopas.Command(*k), d)
    for k in [("sEN", "LMDscandata", (1,)), ("sAN", "Run", (1,)), ("sFA", "", (3,))]
    for d in "AB"
]


def _decode_or_sopas_error(data: bytes) -> None:
    try:
        sopas.decode_frame(data)
    except SopasError:
        pass
    for dialect in "AB":
        try:
            sopas.decode_payload(data, dialect)
        except SopasError:
            pass


@FUZZ
@given(st.binary(max_size=300))
def test_sopas_random_bytes_only_raise_sopas_error(data):
    _decode_or_sopas_error(data)
    _decode_or_sopas_error(b"sSN LMDscandata " + data)


@FUZZ
@given(mutated(SOPAS_SEEDS))
def test_sopas_mutated_telegrams_only_raise_sopas_error(data):
    _decode_or_sopas_error(data)
    payload = data[8:-1] if data[:1] == b"\x02" and data[1:2] == b"\x02" else data[1:-1]
    _decode_or_sopas_error(payload)
    try:
        scan = sopas.decode_frame(data)
    except SopasError:
        return
    if isinstance(scan, ScanTelegram):
        try:
            sopas.to_laser_scan(scan, None)  # type: ignore[arg-type]
        except SopasError:
            pass


@FUZZ
@given(scans(), st.sampled_from("AB"))
def test_scan_round_trip(tel, dialect):
    assert sopas.decode_frame(sopas.encode_scan(tel, dialect)) == tel


@FUZZ
@given(
    st.lists(scans(), min_size=1, max_size=3),
    st.sampled_from("AB"),
    st.lists(st.binary(max_size=20), min_size=4, max_size=4),
    st.data(),
)
def test_sopas_stream_recovers_every_frame_between_garbage(tels, dialect, garbage, data):
    # Garbage free of STX/ETX can never start or end a frame, so every frame survives.
    junk = [bytes(b for b in g if b not in (0x02, 0x03)) for g in garbage]
    stream = (
        b"".join(j + sopas.encode_scan(t, dialect) for j, t in zip(junk, tels, strict=False))
        + junk[-1]
    )
    cuts = sorted(data.draw(st.lists(st.integers(0, len(stream)), max_size=5)))
    s = sopas.SopasStream(dialect)
    out = []
    prev = 0
    for c in [*cuts, len(stream)]:
        out += s.feed(stream[prev:c])
        prev = c
    assert out == tels


@FUZZ
@given(
    st.lists(mutated(SOPAS_SEEDS) | st.binary(max_size=64), max_size=6),
    st.sampled_from([None, "A", "B"]),
)
def test_sopas_stream_never_raises(chunks, dialect):
    s = sopas.SopasStream(dialect)
    for c in chunks:
        for msg in s.feed(c):
            assert isinstance(msg, (sopas.Command, ScanTelegram))
    assert s.stats.bytes_in == sum(map(len, chunks))


# ------------------------------------------------------------------------- MIP

MIP_SEEDS = [
    MIP_NAV_PACKET,
    MIP_AHRS_EULER,
    mip.ack(0x0C, 0x08),
    mip.message_format("nav", [(1, 1)]),
]


def _mip_decode(data: bytes) -> None:
    try:
        pkt = mip.decode_packet(data)
    except MipError:
        return
    try:
        mip.decode_data(pkt)
    except MipError:
        pass
    try:
        mip.acks(pkt)
    except MipError:
        pass


@FUZZ
@given(st.binary(max_size=300))
def test_mip_random_bytes_only_raise_mip_error(data):
    _mip_decode(data)
    body = b"\x75\x65" + data[:1] + bytes([len(data[1:256])]) + data[1:256]
    _mip_decode(body + mip.fletcher(body))  # valid checksum, random fields


@FUZZ
@given(mutated(MIP_SEEDS))
def test_mip_mutated_packets_only_raise_mip_error(data):
    _mip_decode(data)
    _mip_decode(data[:-2] + mip.fletcher(data[:-2]))


@FUZZ
@given(
    st.lists(st.floats(allow_nan=False, width=32), min_size=3, max_size=3),
    st.integers(0, 2**32 - 1),
    st.lists(st.binary(max_size=20), min_size=3, max_size=3),
    st.data(),
)
def test_mip_stream_recovers_packets_between_garbage(euler, ticks, garbage, data):
    pkts = [
        mip.encode_data(mip.AhrsData(euler=mip.Euler(*euler), timestamp=ticks)),
        MIP_NAV_PACKET,
    ]
    junk = [bytes(b for b in g if b != 0x75) for g in garbage]
    stream = junk[0] + pkts[0] + junk[1] + pkts[1] + junk[2]
    cuts = sorted(data.draw(st.lists(st.integers(0, len(stream)), max_size=5)))
    s = mip.MipStream()
    out, prev = [], 0
    for c in [*cuts, len(stream)]:
        out += s.feed(stream[prev:c])
        prev = c
    # A false sync pair inside a packet may cost a resync, never a packet.
    assert [mip.encode_packet(p) for p in out] == pkts


@FUZZ
@given(st.lists(mutated(MIP_SEEDS) | st.binary(max_size=64), max_size=6))
def test_mip_stream_never_raises(chunks):
    s = mip.MipStream()
    for c in chunks:
        for p in s.feed(c):
            assert isinstance(p, mip.MipPacket)


# ------------------------------------------------------------------------ NMEA

NMEA_SEEDS = [
    (NMEA_GGA + "\r\n").encode(),
    nmea.build_rmc(100.0, dt.date(2026, 12, 12), 14.0, 100.0, True, 1.0, 10.0),
    nmea.build_vtg(10.0, 1.0),
    nmea.build_hdt(10.0),
    nmea.build_gga(5.0, math.nan, math.nan, 0),
]


def _nmea_decode(data: bytes) -> None:
    try:
        nmea.parse_line(data)
    except NmeaError:
        pass
    try:
        nmea.parse_line(data.decode("latin-1"))
    except NmeaError:
        pass


@FUZZ
@given(st.binary(max_size=120))
def test_nmea_random_bytes_only_raise_nmea_error(data):
    _nmea_decode(data)
    _nmea_decode(b"$GPGGA," + data)


@FUZZ
@given(st.text(alphabet="$GPGARMCVTHD,*.0123456789NSEWAM-", max_size=90))
def test_nmea_random_sentence_like_text_only_raises_nmea_error(text):
    _nmea_decode(text.encode())
    if "*" not in text:
        body = text.lstrip("$")
        _nmea_decode(f"${body}*{nmea.checksum(body)}".encode())  # valid checksum, random fields


@FUZZ
@given(mutated(NMEA_SEEDS))
def test_nmea_mutated_sentences_only_raise_nmea_error(data):
    _nmea_decode(data)
    text = data.decode("latin-1").strip()
    if text.startswith("$") and "*" in text:
        body = text[1 : text.index("*")]
        if body.isascii():
            _nmea_decode(f"${body}*{nmea.checksum(body)}".encode())


@FUZZ
@given(
    st.floats(-89.9, 89.9),
    st.floats(-179.9, 179.9),
    st.floats(0, 86399.99),
    st.integers(1, 8),
)
def test_gga_round_trip(lat, lon, t, quality):
    fix = nmea.parse_line(nmea.build_gga(t, lat, lon, quality, 7, 1.1, 12.5, -3.0))
    assert abs(fix.lat - lat) < 1e-7 and abs(fix.lon - lon) < 1e-7
    assert fix.quality == quality and fix.num_sats == 7


@FUZZ
@given(st.lists(mutated(NMEA_SEEDS) | st.binary(max_size=100), max_size=8))
def test_nmea_stream_never_raises(chunks):
    s = nmea.NmeaStream()
    for c in chunks:
        s.feed(c)
    assert s.stats.bytes_in == sum(map(len, chunks))
