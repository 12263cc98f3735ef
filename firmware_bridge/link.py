"""One robot's serial link: the Bluetooth handshake, binary and ASCII exchanges, reconnection.

A lost or short reply is retried after a resync. A lost *port* (pyserial's
SerialException: the rfcomm link dropped, the robot switched off) is reopened
with exponential backoff, the handshake is redone and the request sent again;
when the attempts are used up the caller gets a LinkError, and the next call
tries again. Every read has a timeout, so no call can hang.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import serial

from . import protocol as p

try:
    from termios import error as _TermiosError     # tcflush on a hung-up tty raises this, not OSError
except ImportError:                                  # pragma: no cover (not POSIX)
    class _TermiosError(Exception):
        pass

LOST = (serial.SerialException, OSError, _TermiosError)


class LinkError(RuntimeError):
    """The serial link to a robot failed; the robot cannot be driven."""


@dataclass(frozen=True)
class Backoff:
    """Reconnection schedule: ``attempts`` reopenings, waiting base_s, 2·base_s, ... (at most max_s) before each."""
    attempts: int = 3
    base_s: float = 0.2
    max_s: float = 2.0

    def __post_init__(self):
        if self.attempts < 0 or not (0 <= self.base_s <= self.max_s):
            raise ValueError(f"Backoff needs attempts >= 0 and 0 <= base_s <= max_s, got {self}")

    def delays(self) -> list[float]:
        return [min(self.max_s, self.base_s * 2 ** k) for k in range(self.attempts)]


NO_RECONNECT = Backoff(attempts=0)


class Epuck1Link:
    """Handshake (banner, lost first command), binary and ASCII exchanges, reopening a lost port."""

    def __init__(self, port: str, timeout: float = 1.0, retries: int = 3, reconnect: Backoff | None = None):
        self.port = port
        self.timeout = timeout
        self.retries = retries
        self.reconnect = reconnect if reconnect is not None else Backoff()
        self.reconnections = 0                  # successful reopenings so far
        self.serial = None
        try:
            self._open()
            self.firmware = self._handshake()
        except LOST as exc:
            self.close()
            raise LinkError(f"{port}: link lost during the handshake: {exc}") from None
        except LinkError:
            self.close()
            raise

    @property
    def up(self) -> bool:
        return self.serial is not None

    def _open(self) -> None:
        try:
            self.serial = serial.serial_for_url(self.port, baudrate=115200, timeout=self.timeout,
                                                write_timeout=self.timeout)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise LinkError(f"cannot open {self.port}: {exc}") from None

    def _drain(self, quiet: float = 0.1) -> None:
        end = time.monotonic() + 2.0
        while time.monotonic() < end:
            time.sleep(quiet)
            if not self.serial.in_waiting:
                return
            self.serial.reset_input_buffer()

    def _handshake(self) -> str:
        self._drain()                           # the banner
        self.serial.write(b"\r")                # the Bluetooth module often loses the first command
        self._drain()
        for _ in range(3):
            self.serial.write(b"V\r")
            first = self.serial.read_until(b"\r\n")
            if first.startswith(b"v,"):
                self.serial.read_until(b"\r\n")  # "HW version: ..." (absent on some firmwares: a timeout)
                return p.parse_version([first])
            self._drain()
        raise LinkError(f"{self.port}: no version reply from the robot (is it on, selector 3?)")

    # ---- exchanges ------------------------------------------------------------------
    def exchange(self, request: bytes, reply_size: int) -> bytes:
        """Send a binary request and read its reply; a lost or short reply is retried after a resync."""
        return self._on_link(lambda: self._binary(request, reply_size))

    def ascii(self, request: bytes, parse, lines: int = 1, last_timeout: float | None = None):
        """Send an ASCII command line and return ``parse(reply)`` (reply: one line, or a list when lines > 1).

        A reply that does not parse (garbled, cut, stale) is retried after a resync.
        ``last_timeout``: a longer wait for the last line (IR calibration takes time).
        """
        return self._on_link(lambda: self._ascii(request, parse, lines, last_timeout))

    def _binary(self, request: bytes, reply_size: int) -> bytes:
        for _ in range(self.retries + 1):
            self.serial.write(request)
            reply = self.serial.read(reply_size) if reply_size else b""
            if len(reply) == reply_size:
                return reply
            self._resync()
        raise LinkError(f"{self.port}: no complete reply after {self.retries + 1} attempts "
                        f"({len(reply)} of {reply_size} bytes); is the robot still in range?")

    def _ascii(self, request: bytes, parse, lines: int, last_timeout: float | None):
        error = None
        for _ in range(self.retries + 1):
            self.serial.write(request)
            got = []
            for i in range(lines):
                if i == lines - 1 and last_timeout is not None:
                    self.serial.timeout = last_timeout
                try:
                    got.append(self.serial.read_until(b"\r\n"))
                finally:
                    self.serial.timeout = self.timeout
            try:
                return parse(got[0] if lines == 1 else got)
            except p.ProtocolError as exc:
                error = exc
                self._resync()
        raise LinkError(f"{self.port}: no valid reply to {request!r} after {self.retries + 1} attempts: {error}")

    def _resync(self) -> None:
        """After a lost reply: let late bytes arrive, then throw them away so replies line up again."""
        time.sleep(0.02)
        self.serial.reset_input_buffer()

    # ---- losing and regaining the port ------------------------------------------------
    def _on_link(self, attempt):
        if self.serial is None:
            self._reopen("the link was down")
        try:
            return attempt()
        except LOST as exc:
            cause = f"link lost: {exc}"
        self._reopen(cause)
        try:
            return attempt()
        except LOST as exc:
            self._close_serial()
            raise LinkError(f"{self.port}: link lost again right after reconnecting: {exc}") from None

    def _reopen(self, cause: str) -> None:
        """Reopen the port with backoff and redo the handshake; LinkError when the attempts are used up."""
        self._close_serial()
        last = "reconnection disabled"
        for delay in self.reconnect.delays():
            time.sleep(delay)
            try:
                self._open()
                self.firmware = self._handshake()
                self.reconnections += 1
                return
            except LinkError as exc:
                last = str(exc)
            except LOST as exc:
                last = f"lost during the handshake: {exc}"
            self._close_serial()
        n = self.reconnect.attempts
        raise LinkError(f"{self.port}: {cause}; not back after {n} reconnection attempt{'s' * (n != 1)} "
                        f"({last}); is the robot on and in range?")

    def _close_serial(self) -> None:
        if self.serial is not None:
            try:
                self.serial.close()
            except LOST:
                pass
            self.serial = None

    def close(self) -> None:
        self._close_serial()
