"""An e-puck1 firmware emulator on a pseudo-terminal: the real bytes, a simulated body.

It speaks the advanced-sercom subset the bridge uses (ASCII V, D, E, N, Q, L, K,
S; binary D, N, Q, L chained to 0x00; for e-puck2 also 0xF7/0xF8), prints the
firmware banner at start, and moves a simulated e-puck (sim_backend) in
wall-clock time, counting wheel steps. ``K`` stores the current readings as
the firmware's IR offsets (later ``N`` replies subtract them, clamped at 0).
Fault switches: ``lose_first`` (the first command after start is dropped, as the
Bluetooth module often does), ``lose_replies`` and ``garble`` (probabilities
per reply), ``delay_s`` (a slow link), ``pause(seconds)`` (the link goes silent
and everything sent meanwhile is lost), ``drop()`` (the link is gone) and
``drop_after`` (the link drops by itself after that many commands), and
``stuck_wheels`` (speeds are taken but the wheels do not turn: a flat battery).
``received`` counts the commands by protocol and letter, e.g. ("ascii", "N").

Where the real firmwares differ from a tidy protocol, the emulator follows them (sources in
docs/firmware-bridge.md, "What the firmware really does"): e-puck1 has no 0xF7/0xF8 case (the
byte is skipped and the next one read as a command, Asercom.c), a lone 0x00 outside a chain is
ignored, positive bytes inside a chain are skipped until the 0x00, e-puck2 step counters are
int32 (ASCII ``Q`` prints them with %d; binary replies carry their low 16 bits), every 0xF7
packet rewrites every LED, and both models answer ``V`` with two lines. ``pending`` starts the
robot inside an unfinished chain (bytes it already took, e.g. ``bytes([0xB2])``: a connection
dropped mid-exchange), ``steps_at_start`` sets the counters since power-on, and
``delay_next(seconds)`` makes the next reply arrive late. ``last_reply`` is the last reply
sent, so a test can tell a fresh reading from a stale one.
With ``reconnectable=True`` the port is a symlink that stays the same across
``drop()`` and ``reconnect()`` (a new pty: the Bluetooth link coming back),
as ``/dev/rfcommN`` does for a bound robot; the body keeps moving meanwhile.
"""
from __future__ import annotations

import os
from collections import Counter
import select
import shutil
import struct
import tempfile
import threading
import time
import tty

import numpy as np

from controller.epuck import MOTOR_SPEED_LIMIT

from .. import protocol as p
from .emulated_world import EmulatedWorld

# Asercom.c case 'V' / Asercom2.c case 'V': the version line, then "HW version: %X" (from EEPROM)
VERSION_TEXT = {"e-puck1": b"v,Version 1.2.2 August 2008 GCtronic\r\nHW version: 1\r\n",
                "e-puck2": b"v,Version 2.0 January 2018 GCtronic\r\nHW version: 2\r\n"}
# Binary commands each firmware knows, with their payload sizes; any other byte has no case and
# is skipped (the next byte is read as a command). The bridge's own tables are not used here.
E1_PAYLOAD = {p.command_byte(c): n for c, n in (("D", 4), ("L", 2), ("P", 4), ("W", 3), ("N", 0), ("Q", 0),
                                                 ("E", 0))}
E2_PAYLOAD = {**E1_PAYLOAD, 0xF7: 19, 0xF8: 0}


class Epuck1Emulator:
    """``model`` "e-puck2" also answers the sercom v2 packets (0xF7 actuators, 0xF8 all sensors)."""

    def __init__(self, seed: int = 0, lose_first: bool = False, model: str = "e-puck1",
                 lose_replies: float = 0.0, garble: float = 0.0, delay_s: float = 0.0,
                 reconnectable: bool = False, drop_after: int | None = None, calibration_s: float = 0.05,
                 stuck_wheels: bool = False, world: EmulatedWorld | None = None, robot: int = 0,
                 pending: bytes = b"", steps_at_start: int = 0):
        # a robot alone in a 1 m arena, or robot ``robot`` of a world shared with other emulators
        self.world = world or EmulatedWorld(1, (1.0, 1.0), [(0.5, 0.5, 0.0)], seed=seed)
        self.robot = robot
        self.body = self.world.sim
        self._steps_t = 0.0
        self.speeds = np.zeros(2)
        self.steps = np.full(2, float(steps_at_start))  # the motor step counters since power-on
        self.ir_offsets = np.zeros(8, dtype=np.int64)  # set by K
        self.leds = np.zeros(10, dtype=np.int8)        # lit or not, legacy numbering 0..9
        self.lose_first = lose_first
        if model not in ("e-puck1", "e-puck2"):
            raise ValueError(f"model must be e-puck1 or e-puck2, got {model!r}")
        self.model = model
        self._payload = E2_PAYLOAD if model == "e-puck2" else E1_PAYLOAD
        self._pending = bytearray(pending)
        self._delay_next = 0.0
        self._lose_next = 0
        self.last_reply = b""
        self.lose_replies, self.garble, self.delay_s = lose_replies, garble, delay_s
        self.drop_after, self.calibration_s = drop_after, calibration_s
        self.commands = 0                              # commands handled since start
        self.received = Counter()
        self.stuck_wheels = stuck_wheels
        self.dropped_at = None                         # time.monotonic() of the last drop
        self._faults = np.random.default_rng(seed + 7919)      # the emulator's own faults, not the robot's noise
        self._silent_until = 0.0
        self._t0 = time.monotonic()
        self._dir = tempfile.mkdtemp(prefix="epuck-emu-") if reconnectable else None
        self._thread = None
        self._open_link(banner=not pending)         # a robot mid-session printed its banner long ago

    def _open_link(self, banner: bool) -> None:
        self.master, slave = os.openpty()
        tty.setraw(slave)
        self._slave = slave
        self._stop = threading.Event()
        self.pty = os.ttyname(slave)
        if self._dir is None:
            self.port = self.pty
        else:
            self.port = os.path.join(self._dir, "robot")
            tmp = self.port + ".new"
            os.symlink(self.pty, tmp)
            os.replace(tmp, self.port)             # the stable name now points at the new pty
        if banner:
            os.write(self.master, p.BANNER)
        self._thread = threading.Thread(target=self._run, args=(self.master, self._stop),
                                        name="epuck1-emulator", daemon=True)
        self._thread.start()

    # ---- body -------------------------------------------------------------------
    def _catch_up(self) -> None:
        t = self.world.catch_up()
        if not self.stuck_wheels:
            self.steps += self.speeds * (t - self._steps_t)    # the speed held since the last catch-up
        self._steps_t = t

    def _step_counters(self, bits: int = 16) -> list[int]:
        """The counters as sent: binary replies carry the low 16 bits (``n & 0xff, n >> 8``); ASCII
        prints e-puck1's int16 and e-puck2's int32 (motors.c ``int32_t count``) with %d."""
        half = 2 ** (bits - 1)
        wrapped = (np.rint(self.steps).astype(np.int64) + half) % (2 * half) - half
        return wrapped.tolist()

    def _set_speed(self, left: int, right: int) -> None:
        self._catch_up()
        limit = MOTOR_SPEED_LIMIT[self.model]
        self.speeds[:] = np.clip([left, right], -limit, limit)
        self.world.set_speeds(self.robot, *((0.0, 0.0) if self.stuck_wheels else self.speeds))

    def _proximity(self) -> np.ndarray:
        return np.maximum(self.world.proximity(self.robot) - self.ir_offsets, 0)

    def _calibrate(self) -> None:
        self.ir_offsets[:] = 0
        self.ir_offsets[:] = np.mean([self._proximity() for _ in range(8)], axis=0).astype(np.int64)

    # ---- protocol -----------------------------------------------------------------
    def _run(self, master: int, stop: threading.Event) -> None:
        buf, self._pending = self._pending, bytearray()
        while not stop.is_set():
            try:
                ready, _, _ = select.select([master], [], [], 0.02)
                self._catch_up()
                if not ready:
                    continue
                chunk = os.read(master, 4096)
            except (OSError, ValueError):
                return
            if time.monotonic() < self._silent_until:
                continue                                    # paused: what arrives now is lost
            buf += chunk
            while buf and not stop.is_set():
                used = self._handle(buf)
                if used == 0:
                    break
                del buf[:used]
                if self.drop_after is not None and self.commands >= self.drop_after:
                    self.drop_after = None
                    self._close_link()                      # from this thread: no join
                    return

    def _handle(self, buf: bytearray) -> int:
        """Process one complete command at the start of buf; return the bytes used (0: incomplete)."""
        if buf[0] in (0x0A, 0x0D, 0x00):                   # a lone 0x00 is neither mode: ignored
            return 1
        if buf[0] < 0x80:                                  # ASCII line
            for end, byte in enumerate(buf):
                if byte in (0x0A, 0x0D):
                    self.commands += 1
                    self._reply(self._ascii(bytes(buf[:end]).decode("ascii", "replace")))
                    return end + 1
            return 0
        replies, i = bytearray(), 0                        # binary: commands until 0x00
        while i < len(buf) and buf[i] != p.END:
            cmd = buf[i]
            need = self._payload.get(cmd)
            if need is None:                               # no case: skipped, the next byte is a command
                i += 1
                continue
            if i + 1 + need > len(buf):
                return 0
            args = bytes(buf[i + 1: i + 1 + need])
            self.received["binary", chr(-cmd & 0xFF) if cmd < 0xF0 else hex(cmd)] += 1
            if cmd == p.SET_SPEED:
                self._set_speed(*struct.unpack("<hh", args))
            elif cmd == p.GET_PROX:
                replies += struct.pack("<8h", *self._proximity())
            elif cmd == p.GET_STEPS:
                replies += struct.pack("<2h", *self._step_counters())
            elif cmd == p.command_byte("E"):
                replies += struct.pack("<2h", *np.rint(self.speeds).astype(int))
            elif cmd == p.SET_LED:
                if args[0] < len(self.leds):
                    self.leds[args[0]] = args[1] if args[1] < 2 else 1 - self.leds[args[0]]
            elif cmd == p.SET_ACTUATORS:
                self._actuators(args)
            elif cmd == p.GET_SENSORS:
                replies += self._sensors()
            i += 1 + need
        if i >= len(buf):
            return 0
        self.commands += 1
        self._reply(bytes(replies))
        return i + 1

    def _actuators(self, packet: bytes) -> None:
        """Asercom2.c case 0x9: speeds (flags bit 2 clear), then every LED from bytes 5..17."""
        flags = packet[0]
        if flags & 0x01:
            self._calibrate()
        if not flags & 0x04:
            self._set_speed(*struct.unpack_from("<hh", packet, 1))
        bits = packet[5]
        for led, bit in ((0, 0x01), (2, 0x02), (4, 0x04), (6, 0x08), (8, 0x10), (9, 0x20)):
            self.leds[led] = int(bool(bits & bit))
        for k, led in enumerate((1, 3, 5, 7)):
            self.leds[led] = int(any(packet[6 + 3 * k: 9 + 3 * k]))

    def _sensors(self) -> bytes:
        sensors = bytearray(p.SENSORS_SIZE)
        struct.pack_into("<8h", sensors, p.SENSORS_PROX_OFFSET, *self._proximity())
        struct.pack_into("<H", sensors, p.SENSORS_TOF_OFFSET, self.world.tof_mm(self.robot))
        struct.pack_into("<2h", sensors, p.SENSORS_STEPS_OFFSET, *self._step_counters())
        return bytes(sensors)

    def _ascii(self, line: str) -> bytes:
        if not line:
            return b""
        letter = line[0] if line[0] in "bg" else line[0].upper()
        if self.lose_first:
            self.lose_first = False
            return b""
        self.received["ascii", letter] += 1
        if letter == "V":
            return VERSION_TEXT[self.model]
        if letter == "D":
            try:
                _, left, right = line.split(",")
                self._set_speed(int(left), int(right))
            except ValueError:
                return b"z,Command not found\r\n"
            return b"d\r\n"
        if letter == "N":
            return ("n," + ",".join(str(v) for v in self._proximity()) + "\r\n").encode()
        if letter == "Q":
            bits = 32 if self.model == "e-puck2" else 16
            return "q,{},{}\r\n".format(*self._step_counters(bits)).encode()
        if letter == "E":
            return "e,{},{}\r\n".format(*np.rint(self.speeds).astype(int)).encode()
        if letter == "L":
            try:
                _, led, state = line.split(",")
                led, state = int(led), int(state)
            except ValueError:
                return b"z,Command not found\r\n"
            if 0 <= led < len(self.leds):
                self.leds[led] = state if state < 2 else 1 - self.leds[led]
            return b"l\r\n"
        if letter == "K":
            self._write(b"k, Starting calibration - Remove any object in sensors range\r\n")
            time.sleep(self.calibration_s)
            self._calibrate()
            return b"k, Calibration finished\r\n"
        if letter == "S":
            self._set_speed(0, 0)
            self.leds[:] = 0
            return b"s\r\n"
        return b"z,Command not found\r\n"

    def _reply(self, data: bytes) -> None:
        if not data:
            return
        if self._lose_next > 0:
            self._lose_next -= 1
            return
        if self._faults.random() < self.lose_replies:
            return
        if self._faults.random() < self.garble:
            data = bytearray(data)
            data[int(self._faults.integers(len(data)))] ^= 0xFF
            data = bytes(data)
        delay, self._delay_next = self.delay_s + self._delay_next, 0.0
        if delay:
            time.sleep(delay)
        self.last_reply = data
        self._write(data)

    def delay_next(self, seconds: float) -> None:
        """The next reply arrives ``seconds`` late (a Bluetooth hiccup); commands queue meanwhile."""
        self._delay_next = seconds

    def _write(self, data: bytes) -> None:
        try:
            os.write(self.master, data)
        except OSError:
            pass                                            # the link went away meanwhile

    def lose_next(self, n: int) -> None:
        """The next ``n`` replies are not sent (exact tests; ``lose_replies`` is the random fault)."""
        self._lose_next = n

    def pause(self, seconds: float) -> None:
        """The link goes silent for ``seconds``: nothing is answered, what is sent meanwhile is lost."""
        self._silent_until = time.monotonic() + seconds

    def drop(self) -> None:
        """The link is gone (the robot out of range or switched off): the pty closes, the body stays.

        Without ``reconnectable`` it is gone for good; with it, ``reconnect()`` brings it back.
        """
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=2)       # before closing: a closed fd number may be reused at once
        self._close_link()

    def reconnect(self, reset: bool = False, lose_first: bool = False) -> None:
        """The link comes back under the same port name. ``reset``: the robot was power-cycled
        (wheels stopped, banner printed again); otherwise it kept its last speed meanwhile."""
        if self._dir is None:
            raise RuntimeError("reconnect() needs Epuck1Emulator(reconnectable=True) (a stable port name)")
        self.drop()
        if reset:
            self._catch_up()
            self._set_speed(0, 0)
        self.lose_first = lose_first
        self._open_link(banner=reset)

    @property
    def connected(self) -> bool:
        return not self._stop.is_set()

    def _close_link(self) -> None:
        if self.master >= 0:
            self.dropped_at = time.monotonic()
        self._stop.set()
        if self._dir is not None:
            try:
                os.unlink(self.port)                        # nothing answers under that name now
            except FileNotFoundError:
                pass
        fds, self.master, self._slave = (self.master, self._slave), -1, -1
        for fd in fds:
            if fd >= 0:
                os.close(fd)

    def stop(self) -> None:
        self.drop()
        if self._dir is not None:
            shutil.rmtree(self._dir, ignore_errors=True)
