"""What SICK's own driver asks an LMS5xx, and what a real LMS511 answers (docs/PROTOCOLS.md §1.4a).

Test data, written here so that no test reads anything outside the repository.

* :data:`SICK_SCAN_XD_INIT`: the requests sick_scan_xd 3.9.0 sends an LMS5xx while
  it initialises, in order, with its LMS5xx launch file's defaults (``min_ang`` /
  ``max_ang`` ±1.658062789 rad, ``intensity`` on, ``filter_echos`` 2, no
  ``scan_freq``/``ang_res``, no encoder). Read as facts from its
  ``driver/src/sick_scan_common.cpp`` (``init_cmdTables``, ``init_scanner``,
  ``readParseSafetyFields``, ``readLIDinputstate``, ``convertAscii2BinaryCmd``)
  and ``sick_generic_parser.cpp`` (the LMS5xx parameters: one layer, 30 evaluation
  fields, output ranges written, FREchoFilter available, LMS5xx field logic).
  Each entry: the CoLa A payload the driver writes, the CoLa B payload it writes,
  the reply type it waits for.
* :data:`CAPTURED_REPLIES`: CoLa B replies of a real LMS511 (firmware V1.80) to
  that driver, from sick_scan_xd's test captures ``20210302_lms511.pcapng``.
"""

from __future__ import annotations


def _b(name: bytes, params: str = "") -> bytes:
    return name + (b" " + bytes.fromhex(params) if params else b"")


SICK_SCAN_XD_INIT: list[tuple[bytes, bytes, str]] = [
    # checkColaTypeAndSwitchToConfigured: the first request, in the configured dialect.
    (b"sRN SCdevicestate", _b(b"sRN SCdevicestate"), "sRA"),
    # init_cmdTables' sopasCmdChain for a one-layer scanner.
    (b"sMN SetAccessMode 3 F4724744", _b(b"sMN SetAccessMode", "03 F4724744"), "sAN"),
    (b"sWN EIHstCola 0", _b(b"sWN EIHstCola", "01"), "sWA"),  # CoLa A: 0, CoLa B: 1
    (b"sRN FirmwareVersion", _b(b"sRN FirmwareVersion"), "sRA"),
    (b"sRN SCdevicestate", _b(b"sRN SCdevicestate"), "sRA"),
    (b"sRN ODoprh", _b(b"sRN ODoprh"), "sRA"),
    (b"sRN ODpwrc", _b(b"sRN ODpwrc"), "sRA"),
    (b"sRN LocationName", _b(b"sRN LocationName"), "sRA"),
    # init_scanner: read the output range, write it back with the launch file's angles
    # (step as read, −5° … 185° in scanner angles), read it again.
    (b"sRN LMPoutputRange", _b(b"sRN LMPoutputRange"), "sRA"),
    (
        b"sWN LMPoutputRange 1 683 FFFF3CB0 1C3A90",
        _b(b"sWN LMPoutputRange", "0001 00000683 FFFF3CB0 001C3A90"),
        "sWA",
    ),
    (b"sRN LMPoutputRange", _b(b"sRN LMPoutputRange"), "sRA"),
    # readParseSafetyFields: every evaluation field, then the input state.
    *[(f"sRN field{i:03d}".encode(), _b(f"sRN field{i:03d}".encode()), "sRA") for i in range(30)],
    (b"sRN LIDinputstate", _b(b"sRN LIDinputstate"), "sRA"),
    # Scan data content: echo mask 1 (filter_echos 2), remission on, 8 bit, time on.
    (
        b"sWN LMDscandatacfg 1 0 1 0 0 0 0 0 0 0 1 1",
        _b(b"sWN LMDscandatacfg", "01 00 01 00 00 00 00 00 00 00 01 0001"),
        "sWA",
    ),
    (b"sRN LMDscandatacfg", _b(b"sRN LMDscandatacfg"), "sRA"),
    (b"sWN FREchoFilter 2", _b(b"sWN FREchoFilter", "02"), "sWA"),
    # startProtocolSequence: field monitoring events, then start.
    (b"sEN LFErec 1", _b(b"sEN LFErec", "01"), "sEA"),
    (b"sEN LIDoutputstate 1", _b(b"sEN LIDoutputstate", "01"), "sEA"),
    (b"sEN LIDinputstate 1", _b(b"sEN LIDinputstate", "01"), "sEA"),
    (b"sMN LMCstartmeas", _b(b"sMN LMCstartmeas"), "sAN"),
    (b"sMN Run", _b(b"sMN Run"), "sAN"),
    (b"sEN LMDscandata 1", _b(b"sEN LMDscandata", "01"), "sEA"),
]
"""(CoLa A payload, CoLa B payload, expected reply type) of each request, in order."""


def _frame(payload: bytes) -> bytes:
    x = 0
    for byte in payload:
        x ^= byte
    return b"\x02\x02\x02\x02" + len(payload).to_bytes(4, "big") + payload + bytes([x])


CAPTURED_REPLIES: dict[str, bytes] = {
    "SetAccessMode": _frame(b"sAN SetAccessMode \x01"),
    "FirmwareVersion": _frame(b"sRA FirmwareVersion \x00\x09V1.80    "),
    "SCdevicestate": _frame(b"sRA SCdevicestate \x00"),
    "ODoprh": _frame(b"sRA ODoprh \x00\x00\x04\xab"),
    "ODpwrc": _frame(b"sRA ODpwrc \x00\x00\x00\x63"),
    "LocationName": _frame(b"sRA LocationName \x00\x0bSN 18110550"),
    "LMPoutputRange": _frame(
        b"sRA LMPoutputRange " + bytes.fromhex("0001 00000683 ffff3cb0 001c3a90")
    ),
    "field010": _frame(b"sRA field010 \x00"),
    "LIDinputstate": _frame(
        b"sRA LIDinputstate "
        + bytes.fromhex("0000 0029742d 00000000 0001 07b2 01 01 00 00 02 00079950")
    ),
    "LMDscandatacfg": _frame(
        b"sRA LMDscandatacfg " + bytes.fromhex("01 00 01 00 00 00 00 00 00 00 01 0001")
    ),
    "LMCstartmeas": _frame(b"sAN LMCstartmeas \x00"),
    "Run": _frame(b"sAN Run \x01"),
}
"""CoLa B frames of the captured LMS511's replies (the XOR bytes match the capture's)."""

CAPTURED_CHECKSUMS = {
    "SetAccessMode": 0x38,
    "FirmwareVersion": 0x43,
    "SCdevicestate": 0x1F,
    "LocationName": 0x45,
    "LMPoutputRange": 0xCF,
    "field010": 0x33,
    "LIDinputstate": 0x28,
    "LMDscandatacfg": 0x48,
    "Run": 0x34,
}
"""The last byte of each of those frames as captured (cross-checks :func:`_frame`)."""
