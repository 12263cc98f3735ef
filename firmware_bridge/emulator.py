"""An e-puck1 firmware emulator on a pseudo-terminal: the real bytes, a simulated body.

It speaks the advanced-sercom subset the bridge uses (ASCII V, D, N, S; binary
D, N, Q, L chained to 0x00; for e-puck2 also 0xF7/0xF8), prints the firmware
banner at start, and moves a simulated e-puck (sim_backend) in wall-clock time.
Fault switches: ``lose_first`` (the first command after start is dropped, as the
Bluetooth module often does), ``lose_replies`` and ``garble`` (probabilities
per reply), ``delay_s`` (a slow link), ``pause(seconds)`` (the link goes silent
and everything sent meanwhile is lost) and ``drop()`` (the link is gone).
"""
from __future__ import annotations

import os
import select
import struct
import threading
import time
import tty

import numpy as np

from sim_backend.backend import SimBackend

from . import protocol as p

VERSION_TEXT = {"e-puck1": b"v,Version 1.2.2 August 2008 GCtronic (emulated)\r\nHW version: 1\r\n",
                "e-puck2": b"v,Version 2.0 e-puck2 (emulated)\r\nHW version: 2\r\n"}


class Epuck1Emulator:
    """``model`` "e-puck2" also answers the sercom v2 packets (0xF7 actuators, 0xF8 all sensors)."""

    def __init__(self, seed: int = 0, lose_first: bool = False, model: str = "e-puck1",
                 lose_replies: float = 0.0, garble: float = 0.0, delay_s: float = 0.0):
        self.master, slave = os.openpty()
        tty.setraw(slave)
        self.port = os.ttyname(slave)
        self._slave = slave
        self.body = SimBackend(n_arenas=1, robots_per_arena=1, arena_size=(1.0, 1.0), seed=seed)
        self.body.place(0, (0.5, 0.5, 0.0))
        self.speeds = np.zeros(2)
        self.lose_first = lose_first
        self.model = model
        self.lose_replies, self.garble, self.delay_s = lose_replies, garble, delay_s
        self._faults = np.random.default_rng(seed + 7919)      # the emulator's own faults, not the robot's noise
        self._silent_until = 0.0
        self._stop = threading.Event()
        self._t0 = time.monotonic()
        os.write(self.master, p.BANNER)
        self._thread = threading.Thread(target=self._run, name="epuck1-emulator", daemon=True)
        self._thread.start()

    # ---- body -------------------------------------------------------------------
    def _catch_up(self) -> None:
        dt = self.body.world.physics_dt
        while self.body.time() + dt <= time.monotonic() - self._t0:
            self.body.advance(dt)

    def _set_speed(self, left: int, right: int) -> None:
        self.speeds[:] = np.clip([left, right], -1000, 1000)
        self.body.set_wheel_speeds(self.speeds[None, :])

    def _proximity(self) -> np.ndarray:
        return self.body.read_proximity()[0]

    # ---- protocol -----------------------------------------------------------------
    def _run(self) -> None:
        buf = bytearray()
        while not self._stop.is_set():
            ready, _, _ = select.select([self.master], [], [], 0.02)
            self._catch_up()
            if not ready:
                continue
            try:
                chunk = os.read(self.master, 4096)
            except OSError:
                return
            if time.monotonic() < self._silent_until:
                continue                                    # paused: what arrives now is lost
            buf += chunk
            while buf:
                used = self._handle(buf)
                if used == 0:
                    break
                del buf[:used]

    def _handle(self, buf: bytearray) -> int:
        """Process one complete command at the start of buf; return the bytes used (0: incomplete)."""
        if buf[0] in (0x0A, 0x0D, 0x00):
            return 1
        if buf[0] < 0x80:                                  # ASCII line
            for end, byte in enumerate(buf):
                if byte in (0x0A, 0x0D):
                    self._reply(self._ascii(bytes(buf[:end]).decode("ascii", "replace")))
                    return end + 1
            return 0
        replies, i = bytearray(), 0                        # binary: commands until 0x00
        while i < len(buf) and buf[i] != p.END:
            cmd = buf[i]
            need = p.PAYLOAD.get(cmd)
            if need is None:                               # unknown: the firmware would misparse; drop it
                i += 1
                continue
            if i + 1 + need > len(buf):
                return 0
            args = bytes(buf[i + 1: i + 1 + need])
            if cmd == p.SET_SPEED:
                self._set_speed(*struct.unpack("<hh", args))
            elif cmd == p.GET_PROX:
                replies += struct.pack("<8h", *self._proximity())
            elif cmd == p.GET_STEPS:
                replies += struct.pack("<2h", 0, 0)
            elif cmd == p.SET_ACTUATORS and self.model == "e-puck2":
                self._set_speed(*struct.unpack_from("<hh", args, 1))
            elif cmd == p.GET_SENSORS and self.model == "e-puck2":
                sensors = bytearray(p.SENSORS_SIZE)
                struct.pack_into("<8h", sensors, p.SENSORS_PROX_OFFSET, *self._proximity())
                replies += sensors
            i += 1 + need
        if i >= len(buf):
            return 0
        self._reply(bytes(replies))
        return i + 1

    def _ascii(self, line: str) -> bytes:
        if not line:
            return b""
        letter = line[0] if line[0] in "bg" else line[0].upper()
        if self.lose_first:
            self.lose_first = False
            return b""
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
        if letter == "S":
            self._set_speed(0, 0)
            return b"s\r\n"
        return b"z,Command not found\r\n"

    def _reply(self, data: bytes) -> None:
        if not data:
            return
        if self._faults.random() < self.lose_replies:
            return
        if self._faults.random() < self.garble:
            data = bytearray(data)
            data[int(self._faults.integers(len(data)))] ^= 0xFF
            data = bytes(data)
        if self.delay_s:
            time.sleep(self.delay_s)
        os.write(self.master, data)

    def pause(self, seconds: float) -> None:
        """The link goes silent for ``seconds``: nothing is answered, what is sent meanwhile is lost."""
        self._silent_until = time.monotonic() + seconds

    def drop(self) -> None:
        """The link is gone for good (like a robot switched off): the emulator stops and its pty closes."""
        self.stop()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)
        for fd in (self.master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass
