"""carnav's LMS5xx driver never reconnects in a tight loop.

SICK's own driver did, against an emulator it could not initialise: 18 616
connections in 80 s.

Against scanners that fail every connection: one refusing every request with ``sFA``,
one that completes the handshake and then drops the client. The delays between the
driver's connection attempts must follow the bounded exponential backoff, and each
drop is logged with its reason.
"""

import logging
import socket
import threading
import time

import pytest

from hw.clock import ManualClock
from hw.config import ScannerLink
from hw.drivers.base import Backoff
from hw.drivers.lms5xx import Lms5xxDriver
from hw.protocols import sopas
from hw.protocols.sopas import Command, SopasStream

INITIAL, MAXIMUM = 0.05, 0.4


class FailingScanner:
    """A loopback TCP server answering each request with ``reply(cmd)``.

    ``reply`` returns ``(answer, close)``: the command to send (or ``None``) and
    whether to close the connection after it. Records when each connection arrived.
    """

    def __init__(self, reply) -> None:
        self.reply = reply
        self.srv = socket.create_server(("127.0.0.1", 0))
        self.srv.settimeout(0.05)
        self.port = self.srv.getsockname()[1]
        self.accepts: list[float] = []
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._loop, daemon=True)
        self.thread.start()

    def _loop(self) -> None:
        while not self.stop.is_set():
            try:
                sock, _ = self.srv.accept()
            except OSError:
                continue
            self.accepts.append(time.monotonic())
            threading.Thread(target=self._serve, args=(sock,), daemon=True).start()

    def _serve(self, sock: socket.socket) -> None:
        stream = SopasStream(None)
        sock.settimeout(2.0)
        with sock:
            while not self.stop.is_set():
                try:
                    data = sock.recv(4096)
                except OSError:
                    return
                if not data:
                    return
                for msg in stream.feed(data):
                    answer, close = self.reply(msg)
                    if answer is not None:
                        sock.sendall(sopas.encode_command(answer, stream.last_dialect or "B"))
                    if close:
                        return

    def close(self) -> None:
        self.stop.set()
        self.thread.join(2.0)
        self.srv.close()


def _refuse_everything(cmd: Command) -> tuple[Command, bool]:
    return Command("sFA", "", (2,)), False


def _accept_then_drop(cmd: Command) -> tuple[Command | None, bool]:
    """Log in, start, run and subscribe, then close: a scanner losing every client at once."""
    answer = {
        "SetAccessMode": Command("sAN", "SetAccessMode", (1,)),
        "LMCstartmeas": Command("sAN", "LMCstartmeas", (0,)),
        "Run": Command("sAN", "Run", (1,)),
        "LMDscandata": Command("sEA", "LMDscandata", (1,)),
    }.get(cmd.name)
    return answer, cmd.name == "LMDscandata"


def _run(reply, seconds: float, dialect: str = "B") -> tuple[list[float], Lms5xxDriver]:
    scanner = FailingScanner(reply)
    link = ScannerLink(
        host="127.0.0.1",
        port=scanner.port,
        dialect=dialect,
        backoff_initial=INITIAL,
        backoff_max=MAXIMUM,
        reply_timeout=0.5,
        recv_timeout=0.5,
    )
    drv = Lms5xxDriver(link, ManualClock()).start()
    try:
        time.sleep(seconds)
    finally:
        drv.stop()
        scanner.close()
    return scanner.accepts, drv


def _schedule(n: int) -> list[float]:
    b = Backoff(INITIAL, MAXIMUM)
    return [b.next() for _ in range(n)]


@pytest.mark.parametrize("dialect", ["A", "B"])
def test_a_scanner_answering_everything_with_sfa_is_retried_with_bounded_backoff(dialect, caplog):
    with caplog.at_level(logging.WARNING, logger="hw.drivers.lms5xx"):
        accepts, drv = _run(_refuse_everything, 2.5, dialect)
    gaps = [b - a for a, b in zip(accepts, accepts[1:], strict=False)]
    # 0.05, 0.1, 0.2, 0.4, 0.4, … s: about 8 attempts in 2.5 s, not thousands.
    assert 4 <= len(accepts) <= 10, gaps
    for gap, delay in zip(gaps, _schedule(len(gaps)), strict=True):
        assert delay - 0.01 <= gap <= delay + 0.3  # waited the backoff, plus the handshake
    assert drv.stats.reconnect_delay == MAXIMUM and drv.stats.connects == len(accepts)
    assert not drv.connected.is_set()
    warnings = [r.getMessage() for r in caplog.records]
    assert len(warnings) >= len(accepts) - 1
    assert all("refused: sFA unknown method" in w for w in warnings)
    assert f"reconnecting in {MAXIMUM:.2f} s" in warnings[-1]


def test_a_scanner_that_drops_each_client_after_the_handshake_is_not_hammered(caplog):
    # The whole handshake succeeds; the link then dies at once, every time. The backoff
    # must keep growing instead of starting over at each connection.
    with caplog.at_level(logging.WARNING, logger="hw.drivers.lms5xx"):
        accepts, drv = _run(_accept_then_drop, 2.5)
    gaps = [b - a for a, b in zip(accepts, accepts[1:], strict=False)]
    assert 4 <= len(accepts) <= 10, gaps
    for gap, delay in zip(gaps, _schedule(len(gaps)), strict=True):
        assert delay - 0.01 <= gap <= delay + 0.3
    assert drv.stats.disconnects == len(accepts)
    assert any("closed by the scanner" in r.getMessage() for r in caplog.records)


def test_backoff_doubles_up_to_its_bound_and_resets():
    b = Backoff(0.2, 5.0)
    assert [b.next() for _ in range(7)] == [0.2, 0.4, 0.8, 1.6, 3.2, 5.0, 5.0]
    b.reset()
    assert b.next() == 0.2
    for bad in ((0.0, 1.0), (2.0, 1.0), (0.1, float("inf"))):
        with pytest.raises(ValueError, match="backoff"):
            Backoff(*bad)
