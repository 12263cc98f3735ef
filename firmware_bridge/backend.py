"""HardwareBackend: real e-puck1s over Bluetooth serial (or any pyserial URL) behind the backend contract."""
from __future__ import annotations

import atexit
import threading
import time
from types import MappingProxyType

import numpy as np
import serial

from controller.backend import ADD_REMOVE, DETERMINISTIC, PLACE, TRUE_POSES, Backend

from . import protocol as p


class LinkError(RuntimeError):
    """The serial link to a robot failed; the robot cannot be driven."""


class Epuck1Link:
    """One robot's serial link: handshake (banner, lost first command), binary exchanges."""

    def __init__(self, port: str, timeout: float = 1.0, retries: int = 3):
        try:
            self.serial = serial.serial_for_url(port, baudrate=115200, timeout=timeout, write_timeout=timeout)
        except (serial.SerialException, OSError) as exc:
            raise LinkError(f"cannot open {port}: {exc}") from None
        self.port = port
        self.retries = retries
        self.firmware = self._handshake()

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
            lines = [self.serial.read_until(b"\r\n") for _ in range(2)]
            try:
                return p.parse_version(lines)
            except p.ProtocolError:
                self._drain()
        raise LinkError(f"{self.port}: no version reply from the robot (is selector 3 set?)")

    def exchange(self, request: bytes, reply_size: int) -> bytes:
        """Send a binary request and read its reply; a lost or short reply is retried after a resync."""
        for attempt in range(self.retries + 1):
            try:
                self.serial.write(request)
                reply = self.serial.read(reply_size) if reply_size else b""
            except (serial.SerialException, OSError) as exc:
                raise LinkError(f"{self.port}: link lost: {exc}") from None
            if len(reply) == reply_size:
                return reply
            self._resync()
        raise LinkError(f"{self.port}: no complete reply after {self.retries + 1} attempts "
                        f"({len(reply)} of {reply_size} bytes)")

    def _resync(self) -> None:
        """After a lost reply: let late bytes arrive, then throw them away so replies line up again."""
        try:
            time.sleep(0.02)
            self.serial.reset_input_buffer()
        except (serial.SerialException, OSError) as exc:
            raise LinkError(f"{self.port}: link lost: {exc}") from None

    def close(self) -> None:
        try:
            self.serial.close()
        except (serial.SerialException, OSError):
            pass


class HardwareBackend(Backend):
    """e-puck1s (advanced sercom) or e-puck2s (sercom v2) on serial links; ``model`` applies to all."""

    name = "epuck1"
    capabilities = frozenset()
    unsupported = MappingProxyType({
        PLACE: "a physical robot cannot be teleported; experimenters or the homing reset move it",
        TRUE_POSES: "there is no ground truth; poses come from the overhead tracker",
        ADD_REMOVE: "the robots are the ones listed in the lab configuration (hw_configs/)",
        DETERMINISTIC: "real sensors are noisy and the clock is the wall clock",
    })

    def __init__(self, ports, ids=None, timeout: float = 1.0, on_close=None, watchdog_s: float | None = 1.0,
                 model: str = "e-puck1"):
        if model not in ("e-puck1", "e-puck2"):
            raise ValueError(f"model must be e-puck1 or e-puck2, got {model!r}")
        self.model = model
        self.name = model.replace("-", "")
        ports = list(ports)
        if not ports:
            raise ValueError("HardwareBackend needs at least one port")
        self._ids = tuple(ids or [f"epuck{i}" for i in range(len(ports))])
        self._links = []
        try:
            for port in ports:
                self._links.append(Epuck1Link(port, timeout))
        except LinkError:
            self._close_links()
            raise
        self._t0 = time.monotonic()
        self._on_close = on_close
        self._closed = False
        self._lock = threading.Lock()            # one exchange at a time per backend (watchdog vs caller)
        self._last_command = time.monotonic()
        self._moving = False
        self._watchdog = None
        atexit.register(self.close)              # a normal interpreter exit stops the wheels too
        if watchdog_s is not None:
            if not watchdog_s > 0:
                raise ValueError("watchdog_s must be > 0 or None")
            self._watchdog_s = watchdog_s
            self._watchdog = threading.Thread(target=self._watch, name="epuck-watchdog", daemon=True)
            self._watchdog.start()

    def _watch(self) -> None:
        """Stop the robots when no wheel command has come for watchdog_s (the firmware would keep going)."""
        while not self._closed:
            time.sleep(min(0.05, self._watchdog_s / 4))
            if self._moving and time.monotonic() - self._last_command > self._watchdog_s:
                try:
                    self._send_speeds(np.zeros((self.n_robots, 2)))
                except LinkError:
                    pass
                self._moving = False

    @property
    def robot_ids(self) -> tuple[str, ...]:
        return self._ids

    @property
    def firmware(self) -> list[str]:
        return [link.firmware for link in self._links]

    def read_proximity(self) -> np.ndarray:
        with self._lock:
            if self.model == "e-puck2":
                return np.stack([p.parse_sensors_proximity(link.exchange(p.sensors_request(), p.SENSORS_SIZE))
                                 for link in self._links])
            return np.stack([p.parse_proximity(link.exchange(p.proximity_request(), 16)) for link in self._links])

    def _send_speeds(self, speeds: np.ndarray) -> None:
        with self._lock:
            request = p.actuators_request if self.model == "e-puck2" else p.speed_request
            for link, (left, right) in zip(self._links, np.rint(speeds).astype(int)):
                link.exchange(request(left, right), 0)

    def _apply_wheel_speeds(self, speeds: np.ndarray) -> None:
        self._last_command = time.monotonic()
        self._moving = bool(np.any(speeds != 0))
        self._send_speeds(speeds)

    def time(self) -> float:
        return time.monotonic() - self._t0

    def advance(self, dt: float) -> None:
        if dt > 0:
            time.sleep(dt)

    def _close_links(self) -> None:
        for link in self._links:
            link.close()

    def close(self) -> None:
        if self._closed:
            return
        try:
            self.stop()                         # wheels to zero before letting go
        except LinkError:
            pass
        finally:
            self._closed = True
            atexit.unregister(self.close)
            if self._watchdog is not None:
                self._watchdog.join(timeout=1)
            self._close_links()
            if self._on_close is not None:
                self._on_close()


class Epuck2Backend(HardwareBackend):
    """Registered as ``epuck2``: HardwareBackend speaking sercom v2."""

    def __init__(self, ports, **kwargs):
        super().__init__(ports, model="e-puck2", **kwargs)
