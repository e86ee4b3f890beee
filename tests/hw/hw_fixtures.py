"""Worked examples of docs/PROTOCOLS.md §1.2, §1.8, §2.2, §2.6 and a classic NMEA sentence.

Kept here so the tests are self-contained.
"""

COLA_A_SCAN = (
    b"\x02sRA LMDscandata 1 1 12345678 0 0 2A 2B 100F3A2 100F7B0 0 0 0 0 0 9C4 168 0 1 "
    b"DIST1 3F800000 00000000 FFFF3CB0 1388 5 4D2 0 7FFF 9C40 C 1 RSSI1 3F800000 00000000 "
    b"FFFF3CB0 1388 5 C8 0 78 40 FF 0 0 0 0 0\x03"
)

COLA_B_SCAN = bytes.fromhex(
    "02 02 02 02 00 00 00 7D 73 52 41 20 4C 4D 44 73 63 61 6E 64 61 74 61 20"
    " 00 01 00 01 12 34 56 78 00 00 00 2A 00 2B 01 00 F3 A2 01 00 F7 B0 00 00"
    " 00 00 00 00 00 00 09 C4 00 00 01 68 00 00 00 01 44 49 53 54 31 3F 80 00"
    " 00 00 00 00 00 FF FF 3C B0 13 88 00 05 04 D2 00 00 7F FF 9C 40 00 0C 00"
    " 01 52 53 53 49 31 3F 80 00 00 00 00 00 00 FF FF 3C B0 13 88 00 05 C8 00"
    " 78 40 FF 00 00 00 00 00 00 00 00 00 00 09"
)

COLA_B_COMMANDS = {
    ("sEN", "LMDscandata", (1,)): bytes.fromhex(
        "02 02 02 02 00 00 00 11 73 45 4E 20 4C 4D 44 73 63 61 6E 64 61 74 61 20 01 33"
    ),
    ("sRN", "LMDscandata", ()): bytes.fromhex(
        "02 02 02 02 00 00 00 0F 73 52 4E 20 4C 4D 44 73 63 61 6E 64 61 74 61 05"
    ),
    ("sMN", "SetAccessMode", (3, 0xF4724744)): bytes.fromhex(
        "02 02 02 02 00 00 00 17 73 4D 4E 20 53 65 74 41 63 63 65 73 73 4D 6F 64 65 20"
        " 03 F4 72 47 44 B3"
    ),
}

MIP_CHECKSUM_VECTORS = [
    bytes.fromhex("75 65 0C 02 02 06 F0 F7"),
    bytes.fromhex("75 65 0C 03 03 30 03 1F 45"),
    bytes.fromhex("75 65 0C 05 05 64 18 6D 01 DA 83"),
]

MIP_NAV_PACKET = bytes.fromhex(
    "75 65 82 44"
    " 08 10 00 02 00 02 00 00"
    " 1C 01 40 44 DA 51 19 CE 07 5F C0 55 8F 0F 27 BB 2F EC 40 6B 90 00 00 00 00 00 00 01"
    " 10 02 3F C0 00 00 BE 80 00 00 00 00 00 00 00 01"
    " 10 05 3C 8E FA 35 BD 0E FA 35 3F C9 0F DB 00 01"
    " 0C 76"
)

MIP_AHRS_EULER = bytes.fromhex("75 65 80 0E 0E 0C 00 00 00 00 00 00 00 00 3F C9 0F DB 74 71")

NMEA_GGA = "$GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,*47"
