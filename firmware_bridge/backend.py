"""HardwareBackend: real e-puck1s over Bluetooth serial (or any pyserial URL) behind the backend contract."""
from __future__ import annotations

import threading

import numpy as np

from .drivers import Driver
from .link import NO_RECONNECT, QUIET_S, Backoff, Epuck1Link, LinkError
from .perception import SOURCES
from .robot_backend import RobotBackend

__all__ = ["Backoff", "Epuck1Link", "Epuck2Backend", "HardwareBackend", "LinkError", "NO_RECONNECT"]


class HardwareBackend(RobotBackend):
    """e-puck1s (advanced sercom) or e-puck2s (sercom v2) on serial links; ``model`` applies to all.

    ``protocol``: "binary" (default) or "ascii". ``reconnect``: a Backoff for reopening a lost
    port (NO_RECONNECT: fail at once). The other options (watchdog, IR baseline and gain,
    perception, clock scale) are RobotBackend's; perception 'tof' needs e-puck2s on the binary
    protocol (the 0xF8 packet).
    """

    name = "epuck1"
    perception_sources = SOURCES

    def __init__(self, ports, ids=None, timeout: float = 1.0, on_close=None, watchdog_s: float | None = 1.0,
                 model: str = "e-puck1", protocol: str = "binary", reconnect: Backoff | None = None,
                 ir_baseline=None, clock_scale: float = 1.0, quiet_s: float = QUIET_S, perception=None,
                 ir_gain=None):
        if model not in ("e-puck1", "e-puck2"):
            raise ValueError(f"model must be e-puck1 or e-puck2, got {model!r}")
        self.model = model
        self.name = model.replace("-", "")
        ports = list(ports)
        if not ports:
            raise ValueError("HardwareBackend needs at least one port")
        if "tof" in (perception or ()) and (model != "e-puck2" or protocol != "binary"):
            raise ValueError("perception 'tof' needs e-puck2s on the binary protocol (the 0xF8 packet)")
        super().__init__(ids or [f"epuck{i}" for i in range(len(ports))], len(ports), watchdog_s=watchdog_s,
                         on_close=on_close, clock_scale=clock_scale, ir_baseline=ir_baseline, ir_gain=ir_gain,
                         perception=perception)
        self._links, self._drivers = [], []
        try:
            for port in ports:
                self._links.append(Epuck1Link(port, timeout, reconnect=reconnect, quiet_s=quiet_s))
                self._drivers.append(Driver(self._links[-1], model, protocol))
        except (LinkError, ValueError):
            self._close_links()
            raise
        self._lock = threading.Lock()            # one exchange at a time per backend (watchdog vs caller)
        self._start()

    @property
    def firmware(self) -> list[str]:
        return [link.firmware for link in self._links]

    @property
    def links(self) -> tuple[Epuck1Link, ...]:
        return tuple(self._links)

    @property
    def discarded_exchanges(self) -> dict[str, int]:
        """Per robot, the exchanges thrown away because the reply could not be trusted."""
        return {rid: link.discarded for rid, link in zip(self._ids, self._links)}

    def _read_sensors(self):
        tof = {}
        with self._lock:
            rows = []
            for i, driver in enumerate(self._drivers):
                if self.perception[i] == "tof":
                    row, tof[i] = driver.proximity_and_tof()
                else:
                    row = driver.proximity()
                rows.append(row)
        return np.stack(rows).astype(np.int32), tof

    def _send_speeds(self, speeds: np.ndarray) -> None:
        """Every robot is commanded even if one link fails (a dead robot must not keep the others driving)."""
        errors = []
        with self._lock:
            for driver, (left, right) in zip(self._drivers, np.rint(speeds).astype(int)):
                try:
                    driver.set_speed(int(left), int(right))
                except LinkError as exc:
                    errors.append(str(exc))
        if errors:
            raise LinkError("; ".join(errors))

    def _close_links(self) -> None:
        for link in self._links:
            link.close()

    def _release(self) -> None:
        with self._lock:                    # not under a watchdog attempt still reconnecting
            self._close_links()


class Epuck2Backend(HardwareBackend):
    """Registered as ``epuck2``: HardwareBackend speaking sercom v2."""

    def __init__(self, ports, **kwargs):
        super().__init__(ports, model="e-puck2", **kwargs)
