"""HardwareBackend: real e-puck1s over Bluetooth serial (or any pyserial URL) behind the backend contract."""
from __future__ import annotations

import atexit
import threading
import time
from types import MappingProxyType

import numpy as np

from controller.backend import ADD_REMOVE, DETERMINISTIC, IR_MAX_RAW, N_IR, PLACE, TRUE_POSES, Backend

from .drivers import Driver
from .perception import SOURCES, tof_counts
from .link import NO_RECONNECT, QUIET_S, Backoff, Epuck1Link, LinkError

__all__ = ["Backoff", "Epuck1Link", "Epuck2Backend", "HardwareBackend", "LinkError", "NO_RECONNECT"]


class HardwareBackend(Backend):
    """e-puck1s (advanced sercom) or e-puck2s (sercom v2) on serial links; ``model`` applies to all.

    ``protocol``: "binary" (default) or "ascii". ``reconnect``: a Backoff for reopening a lost
    port (NO_RECONNECT: fail at once). ``ir_baseline``: per robot, None or 8 counts measured with
    nothing in range (``python -m firmware_bridge calibrate``); read_proximity() then returns
    raw - baseline clipped at 0, so "far" reads about 0 on every robot whatever its own IR floor.
    """

    name = "epuck1"
    capabilities = frozenset()
    unsupported = MappingProxyType({
        PLACE: "a physical robot cannot be teleported; experimenters or the homing reset move it",
        TRUE_POSES: "there is no ground truth; poses come from the overhead tracker",
        ADD_REMOVE: "the robots are the ones listed in the lab configuration (hw_configs/)",
        DETERMINISTIC: "real sensors are noisy and the clock is the wall clock",
    })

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
        self._ids = tuple(ids or [f"epuck{i}" for i in range(len(ports))])
        self._baseline = self._check_baseline(ir_baseline, len(ports))
        self.perception = tuple(perception or ["ir"] * len(ports))
        if len(self.perception) != len(ports) or not set(self.perception) <= set(SOURCES):
            raise ValueError(f"perception must give one of {', '.join(SOURCES)} per robot, got {self.perception}")
        if "tof" in self.perception and (model != "e-puck2" or protocol != "binary"):
            raise ValueError("perception 'tof' needs e-puck2s on the binary protocol (the 0xF8 packet)")
        self._gain = np.asarray([1.0 if g is None else float(g) for g in (ir_gain or [None] * len(ports))])
        if self._gain.shape != (len(ports),) or not np.all(self._gain > 0):
            raise ValueError(f"ir_gain must give None or a factor > 0 per robot, got {ir_gain!r}")
        self.tracked = None                        # a perception.TrackedProximity, for 'tracker' robots
        self._commanded = np.zeros((len(ports), 2))   # the last wheel speeds sent (tracker dead reckoning)
        self._links, self._drivers = [], []
        try:
            for port in ports:
                self._links.append(Epuck1Link(port, timeout, reconnect=reconnect, quiet_s=quiet_s))
                self._drivers.append(Driver(self._links[-1], model, protocol))
        except (LinkError, ValueError):
            self._close_links()
            raise
        self._t0 = time.monotonic()
        if not clock_scale > 0:
            raise ValueError(f"clock_scale must be > 0, got {clock_scale!r}")
        self.clock_scale = float(clock_scale)      # > 1 only for emulated robots on a scaled clock (dry runs)
        self.emulated_world = None                 # set by open_lab for emulated robots (the camera's truth)
        self._on_close = on_close
        self._closed = self._closing = False
        self._lock = threading.Lock()            # one exchange at a time per backend (watchdog vs caller)
        self._last_command = time.monotonic()
        self._moving = False
        self.watchdog_stops = 0                  # times the watchdog stopped the robots
        self._watchdog = None
        atexit.register(self.close)              # a normal interpreter exit stops the wheels too
        if watchdog_s is not None:
            if not watchdog_s > 0:
                raise ValueError("watchdog_s must be > 0 or None")
            self._watchdog_s = watchdog_s
            self._watchdog = threading.Thread(target=self._watch, name="epuck-watchdog", daemon=True)
            self._watchdog.start()

    @staticmethod
    def _check_baseline(baseline, n: int):
        if baseline is None:
            return None
        rows = [np.zeros(N_IR) if row is None else np.asarray(row, dtype=np.float64) for row in baseline]
        if len(rows) != n or any(r.shape != (N_IR,) or not np.all((r >= 0) & (r <= IR_MAX_RAW)) for r in rows):
            raise ValueError(f"ir_baseline must give, for each of the {n} robots, None or {N_IR} counts in 0..4095")
        return np.rint(np.stack(rows)).astype(np.int32)

    def _watch(self) -> None:
        """Stop the robots when no wheel command has come for watchdog_s (the firmware would keep going).

        A robot whose link is down cannot be stopped: the watchdog keeps trying (each try reconnects
        with backoff), so a robot that comes back is stopped at once.
        """
        while not self._closed:
            time.sleep(min(0.05, self._watchdog_s / 4))
            if self._moving and not self._closing and time.monotonic() - self._last_command > self._watchdog_s:
                try:
                    self._send_speeds(np.zeros((self.n_robots, 2)))
                    self._moving = False
                    self._commanded = np.zeros((self.n_robots, 2))
                    self._tell_tracked()
                    self.watchdog_stops += 1
                except LinkError:
                    pass

    @property
    def robot_ids(self) -> tuple[str, ...]:
        return self._ids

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

    def read_proximity(self) -> np.ndarray:
        """Every robot's 8 counts from its perception source (firmware_bridge.perception).

        The robot's own IR is read whatever the source: the exchange also shows the link is alive."""
        tof = {}
        with self._lock:
            rows = []
            for i, driver in enumerate(self._drivers):
                if self.perception[i] == "tof":
                    row, tof[i] = driver.proximity_and_tof()
                else:
                    row = driver.proximity()
                rows.append(row)
        raw = np.stack(rows).astype(np.int32)
        if self._baseline is not None:
            raw = np.clip(raw - self._baseline, 0, IR_MAX_RAW).astype(np.int32)
        if np.any(self._gain != 1.0):
            raw = np.clip(np.rint(raw * self._gain[:, None]), 0, IR_MAX_RAW).astype(np.int32)
        for i, source in enumerate(self.perception):
            if source == "tof":
                raw[i] = np.rint(tof_counts(tof[i]))
            elif source == "tracker":
                if self.tracked is None:
                    raise RuntimeError("perception 'tracker' needs tracked poses: set backend.tracked "
                                       "(the lab node does, from the tracker's pose topics)")
                raw[i] = np.rint(self.tracked.counts(i))
        return raw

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

    def _tell_tracked(self) -> None:
        if self.tracked is not None:             # 'tracker' perception reckons poses through the commands
            self.tracked.command(self._commanded)

    def _apply_wheel_speeds(self, speeds: np.ndarray) -> None:
        self._commanded = np.array(speeds, dtype=np.float64)
        self._tell_tracked()
        self._last_command = time.monotonic()
        self._moving = bool(np.any(speeds != 0))
        try:
            self._send_speeds(speeds)
        except LinkError:
            self._moving = True       # a robot that did not get the command may still be driving
            raise

    def time(self) -> float:
        return (time.monotonic() - self._t0) * self.clock_scale

    def advance(self, dt: float) -> None:
        if dt > 0:
            time.sleep(dt / self.clock_scale)

    def _close_links(self) -> None:
        for link in self._links:
            link.close()

    def close(self) -> None:
        def release():
            with self._lock:                    # not under a watchdog attempt still reconnecting
                self._close_links()
        close_robots(self, release)


class Epuck2Backend(HardwareBackend):
    """Registered as ``epuck2``: HardwareBackend speaking sercom v2."""

    def __init__(self, ports, **kwargs):
        super().__init__(ports, model="e-puck2", **kwargs)


def close_robots(backend, release) -> None:
    """Close a robot backend once: wheels to zero first (a dead link is no reason not to let go),
    then stop its watchdog, ``release()`` its links and call its ``on_close``."""
    if backend._closed:
        return
    backend._closing = True                     # the watchdog starts no new attempt
    try:
        backend.stop()
    except LinkError:
        pass
    finally:
        backend._closed = True
        atexit.unregister(backend.close)
        if backend._watchdog is not None:
            backend._watchdog.join(timeout=1)
        release()
        if backend._on_close is not None:
            backend._on_close()
