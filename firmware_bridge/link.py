"""One robot's serial link: the Bluetooth handshake, binary and ASCII exchanges, reconnection.

Binary replies carry no framing, so a reading is handed on only when nothing else was in the
buffer: unrequested bytes before a request, a short reply, or bytes beyond the reply make the
exchange a discarded one (counted in ``discards``), the link is drained until it has been quiet
for ``quiet_s`` (GCtronic's epuck_driver_cpp waits for 0.5 s of silence) and the request is sent
again. The handshake first sends zero bytes: a robot left inside an unfinished binary chain
(a connection dropped mid-exchange) takes them as payload and terminator, an idle one ignores
them (Asercom.c / Asercom2.c main loop), so no robot needs a power cycle.
A lost *port* (pyserial's
SerialException: the rfcomm link dropped, the robot switched off) is reopened
with exponential backoff, the handshake is redone and the request sent again;
when the attempts are used up the caller gets a LinkError, and the next call
tries again. Every read has a timeout, so no call can hang.
"""
from __future__ import annotations

import time
from collections import Counter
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


class ModelMismatch(LinkError):
    """The robot's version reply names another model than the one configured."""


QUIET_S = 0.5            # GCtronic epuck_driver_cpp clearCommunicationBuffer(): 0.5 s of silence
MAX_DRAIN_S = 5.0        # a link that never goes quiet is not a robot answering requests
# The largest binary payload of either firmware is 35 bytes (e-puck1 'w', RGB panel); one more zero
# terminates the chain. Zeros as payload mean speed 0 / LEDs off.
UNWIND = bytes(36)

SELECTORS = {   # GCtronic main_c.c lines 96-97; e-puck2_main-processor src/main.c lines 139, 214, 541
    "e-puck1": "an e-puck1 answers on selector 3",
    "e-puck2": ("an e-puck2 answers on selector 3 over Bluetooth and on selector 8 over USB; on selector 0 it runs the "
                "Aseba VM, which answers only on CAN"),
}
SELECTOR_HINT = "; ".join(SELECTORS.values())


def no_version_reply(heard: bytes, model: str | None = None) -> str:
    """What the silence (or the noise) in place of a version reply says about the robot's selector."""
    hint = SELECTORS.get(model, SELECTOR_HINT)
    if not heard:
        return (f"no answer to V: the robot is off, out of range, or on a selector that does not speak sercom "
                f"({hint})")
    return (f"the robot sent {heard[:40]!r} but no sercom version reply: it is probably running a demo "
            f"selector, not the sercom one ({hint})")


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

    def __init__(self, port: str, timeout: float = 1.0, retries: int = 3, reconnect: Backoff | None = None,
                 quiet_s: float = QUIET_S, expected_model: str | None = None):
        self.port = port
        self.timeout = timeout
        self.quiet_s = quiet_s
        self.expected_model = expected_model    # refused at every handshake when the robot answers as another
        self.discards: Counter = Counter()      # exchanges thrown away, by reason
        self.discarded_bytes = 0
        self.hw_version = None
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
            # exclusive: a second opener of the same port (another experiment, a stale reconnection) is refused
            # instead of silently sharing the robot's bytes ("multiple access on port")
            self.serial = serial.serial_for_url(self.port, baudrate=115200, timeout=self.timeout,
                                                write_timeout=self.timeout, exclusive=True)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise LinkError(f"cannot open {self.port}: {exc}") from None

    def _drain(self) -> int:
        """Read and drop everything until the link has been quiet for quiet_s; the bytes dropped."""
        dropped, end = 0, time.monotonic() + MAX_DRAIN_S
        self.serial.timeout = self.quiet_s
        try:
            while time.monotonic() < end:
                got = self.serial.read(max(1, self.serial.in_waiting))
                if not got:
                    return dropped
                dropped += len(got)
        finally:
            self.serial.timeout = self.timeout
        raise LinkError(f"{self.port}: the robot kept sending for {MAX_DRAIN_S:.0f} s without being asked; "
                        f"is another program talking to it, or is it on a demo selector? ({SELECTOR_HINT})")

    def _handshake(self) -> str:
        # zeros end any binary chain left open (the banner, a late reply: drained with the rest);
        # "\r" ends an unfinished ASCII line and is the throw-away command the Bluetooth module may lose
        self.serial.write(UNWIND + b"\r")
        self._drain()
        heard = b""
        for _ in range(3):
            self.serial.write(b"V\r")
            first = self.serial.read_until(b"\r\n")
            if first.startswith(b"v,"):
                second = self.serial.read_until(b"\r\n")  # "HW version: ..." (absent on some firmwares: a timeout)
                self.hw_version = second.strip().decode("ascii", "replace") or None
                firmware = p.parse_version([first])
                self.check_model(firmware)
                return firmware
            heard += first
            self._drain()
        raise LinkError(f"{self.port}: {no_version_reply(heard, self.expected_model)}")

    def check_model(self, firmware: str) -> None:
        detected = p.model_from_version(firmware)
        if self.expected_model is not None and detected is not None and detected != self.expected_model:
            raise ModelMismatch(f"{self.port}: the robot is an {detected} (version reply {firmware!r}) but is "
                                f"configured as an {self.expected_model}; set its model to {detected!r}")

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
            self._discard_unrequested()
            self.serial.write(request)
            reply = self.serial.read(reply_size) if reply_size else b""
            if len(reply) == reply_size and not self.serial.in_waiting:
                return reply
            self._discard("short reply" if len(reply) < reply_size else "bytes beyond the reply", len(reply))
        raise LinkError(f"{self.port}: no complete reply after {self.retries + 1} attempts "
                        f"({len(reply)} of {reply_size} bytes); is the robot still in range?")

    def _ascii(self, request: bytes, parse, lines: int, last_timeout: float | None):
        error = None
        for _ in range(self.retries + 1):
            self._discard_unrequested()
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
                self._discard("invalid reply", sum(len(line) for line in got))
        raise LinkError(f"{self.port}: no valid reply to {request!r} after {self.retries + 1} attempts: {error}")

    def _discard_unrequested(self) -> None:
        """Bytes waiting before a request are a late reply to an earlier one: never read as this one's."""
        if self.serial.in_waiting:
            self._discard("unrequested bytes before a request", 0)

    def _discard(self, reason: str, nbytes: int) -> None:
        """Throw away this exchange and everything still coming, so the next reply lines up again."""
        self.discards[reason] += 1
        self.discarded_bytes += nbytes + self._drain()

    @property
    def discarded(self) -> int:
        """Exchanges thrown away so far (late, short, shifted or invalid replies)."""
        return sum(self.discards.values())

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
