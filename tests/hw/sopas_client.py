"""A bare SOPAS test client: frames requests by hand, reads replies with the codec."""

import socket
import time

from hw.protocols.sopas import SopasStream

WAIT = 5.0


def frame(payload: bytes, dialect: str) -> bytes:
    """A request frame, built independently of the codec."""
    if dialect == "A":
        return b"\x02" + payload + b"\x03"
    x = 0
    for byte in payload:
        x ^= byte
    return b"\x02\x02\x02\x02" + len(payload).to_bytes(4, "big") + payload + bytes([x])


class Client:
    """A bare SOPAS client: send one request, read one reply (raw bytes kept)."""

    def __init__(self, port: int, dialect: str) -> None:
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=WAIT)
        self.dialect = dialect
        self.stream = SopasStream(dialect)
        self.raw = b""
        self.pending: list = []

    def ask(self, payload: bytes):
        self.raw = b""
        self.sock.sendall(frame(payload, self.dialect))
        return self.next()

    def next(self):
        deadline = time.monotonic() + WAIT
        while not self.pending and time.monotonic() < deadline:
            data = self.sock.recv(65536)
            assert data, "the emulator closed the connection"
            self.raw += data
            self.pending += self.stream.feed(data)
        assert self.pending, "no reply"
        return self.pending.pop(0)

    def close(self) -> None:
        self.sock.close()
