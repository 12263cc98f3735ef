"""RobotBackend: what every real-robot backend shares, whatever carries its bytes (serial, CAN).

A wheel watchdog thread, the wall clock (scaled only for emulated robots), close that stops the
wheels first and is safe to call twice, a stop at interpreter exit, and the proximity pipeline
(per-robot IR baseline and partner gain, then the robot's perception source). A transport
subclass opens its links, then calls ``_start()``, and implements ``_read_sensors``,
``_send_speeds`` and ``_release``.
"""
from __future__ import annotations

import abc
import atexit
import threading
import time
from types import MappingProxyType

import numpy as np

from controller.backend import ADD_REMOVE, DETERMINISTIC, IR_MAX_RAW, N_IR, PLACE, TRUE_POSES, Backend

from .link import LinkError
from .perception import SOURCES, tof_counts


class RobotBackend(Backend):
    """``ids``: one per robot. ``watchdog_s``: stop the wheels when no wheel command came for that
    long (None: never; the firmwares keep their last speed forever). ``ir_baseline``: per robot,
    None or 8 counts measured with nothing in range (read_proximity then returns raw - baseline
    clipped at 0). ``ir_gain``: per robot, None or a factor (partner calibration). ``perception``:
    per robot, one of ``perception_sources``. ``clock_scale`` > 1 only for emulated robots on a
    scaled clock (dry runs)."""

    capabilities = frozenset()
    unsupported = MappingProxyType({
        PLACE: "a physical robot cannot be teleported; experimenters or the homing reset move it",
        TRUE_POSES: "there is no ground truth; poses come from the overhead tracker",
        ADD_REMOVE: "the robots are the ones listed in the lab configuration (hw_configs/)",
        DETERMINISTIC: "real sensors are noisy and the clock is the wall clock",
    })
    perception_sources = ("ir", "tracker")       # what this transport can give (serial e-puck2s add 'tof')

    def __init__(self, ids, n: int, *, watchdog_s: float | None = 1.0, on_close=None, clock_scale: float = 1.0,
                 ir_baseline=None, ir_gain=None, perception=None):
        self._ids = tuple(ids)
        if len(self._ids) != n or len(set(self._ids)) != n:
            raise ValueError(f"give {n} distinct robot ids, got {list(self._ids)}")
        self._baseline = self._check_baseline(ir_baseline, n)
        self.perception = tuple(perception or ["ir"] * n)
        if len(self.perception) != n or not set(self.perception) <= set(SOURCES):
            raise ValueError(f"perception must give one of {', '.join(SOURCES)} per robot, got {self.perception}")
        refused = sorted(set(self.perception) - set(self.perception_sources))
        if refused:
            raise ValueError(f"perception {refused[0]!r} is not available on the {self.name} backend "
                             f"(it gives {', '.join(self.perception_sources)})")
        self._gain = np.asarray([1.0 if g is None else float(g) for g in (ir_gain or [None] * n)])
        if self._gain.shape != (n,) or not np.all(self._gain > 0):
            raise ValueError(f"ir_gain must give None or a factor > 0 per robot, got {ir_gain!r}")
        if not clock_scale > 0:
            raise ValueError(f"clock_scale must be > 0, got {clock_scale!r}")
        if watchdog_s is not None and not watchdog_s > 0:
            raise ValueError("watchdog_s must be > 0 or None")
        self.clock_scale = float(clock_scale)
        self._watchdog_s = watchdog_s
        self._on_close = on_close
        self.tracked = None                        # a perception.TrackedProximity, for 'tracker' robots
        self.emulated_world = None                 # set by open_lab for emulated robots (the camera's truth)
        self._commanded = np.zeros((n, 2))         # the last wheel speeds sent (tracker dead reckoning)
        self._moving = False
        self._closed = self._closing = False
        self._watchdog = None
        self.watchdog_stops = 0                    # times the watchdog stopped the robots

    def _start(self) -> None:
        """The links are open: start the clock, the exit stop and the watchdog."""
        self._t0 = self._last_command = time.monotonic()
        atexit.register(self.close)                # a normal interpreter exit stops the wheels too
        if self._watchdog_s is not None:
            self._watchdog = threading.Thread(target=self._watch, name=f"{self.name}-watchdog", daemon=True)
            self._watchdog.start()

    @staticmethod
    def _check_baseline(baseline, n: int):
        if baseline is None:
            return None
        rows = [np.zeros(N_IR) if row is None else np.asarray(row, dtype=np.float64) for row in baseline]
        if len(rows) != n or any(r.shape != (N_IR,) or not np.all((r >= 0) & (r <= IR_MAX_RAW)) for r in rows):
            raise ValueError(f"ir_baseline must give, for each of the {n} robots, None or {N_IR} counts in 0..4095")
        return np.rint(np.stack(rows)).astype(np.int32)

    # ---- what a transport implements ------------------------------------------------------------
    @abc.abstractmethod
    def _read_sensors(self) -> tuple[np.ndarray, dict]:
        """((n, 8) raw IR counts, {robot: time-of-flight mm} for the 'tof' robots); LinkError if a robot is lost."""

    @abc.abstractmethod
    def _send_speeds(self, speeds: np.ndarray) -> None:
        """Command every robot (all of them even if one fails); LinkError naming the ones that failed."""

    @abc.abstractmethod
    def _release(self) -> None:
        """Let go of the links (the wheels are already stopped, or cannot be)."""

    # ---- the contract ---------------------------------------------------------------------------
    @property
    def robot_ids(self) -> tuple[str, ...]:
        return self._ids

    def read_proximity(self) -> np.ndarray:
        """Every robot's 8 counts from its perception source (firmware_bridge.perception).

        The robot's own IR is read whatever the source: the exchange also shows the link is alive."""
        raw, tof = self._read_sensors()
        raw = np.asarray(raw, dtype=np.int32)
        if self._baseline is not None:
            raw = np.clip(raw - self._baseline, 0, IR_MAX_RAW).astype(np.int32)
        if np.any(self._gain != 1.0):
            raw = np.clip(np.rint(raw * self._gain[:, None]), 0, IR_MAX_RAW).astype(np.int32)
        for i, source in enumerate(self.perception):
            if source == "tof":
                raw[i] = np.rint(tof_counts(tof[i]))
        tracked = [i for i, source in enumerate(self.perception) if source == "tracker"]
        if tracked:
            if self.tracked is None:
                raise RuntimeError("perception 'tracker' needs tracked poses: set backend.tracked "
                                   "(the lab node does, from the tracker's pose topics)")
            raw[tracked] = np.rint(self.tracked.counts_many(tracked))   # one reckoning for all of them
        return raw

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

    def _watch(self) -> None:
        """Stop the robots when no wheel command has come for watchdog_s (the firmware would keep going).

        A robot that cannot be reached cannot be stopped: the watchdog keeps trying, so a robot
        that comes back is stopped at once."""
        while not self._closed:
            time.sleep(min(0.05, self._watchdog_s / 4))
            if self._moving and not self._closing and time.monotonic() - self._last_command > self._watchdog_s:
                try:
                    self._send_speeds(np.zeros((self.n_robots, 2)))
                except LinkError:
                    continue
                self._moving = False
                self._commanded = np.zeros((self.n_robots, 2))
                self._tell_tracked()
                self.watchdog_stops += 1

    def time(self) -> float:
        return (time.monotonic() - self._t0) * self.clock_scale

    def advance(self, dt: float) -> None:
        if dt > 0:
            time.sleep(dt / self.clock_scale)

    def close(self) -> None:
        """Wheels to zero first (a dead link is no reason not to let go), then stop the watchdog,
        release the links and call ``on_close``; the second call does nothing."""
        if self._closed:
            return
        self._closing = True                     # the watchdog starts no new attempt
        try:
            self.stop()
        except LinkError:
            pass
        finally:
            self._closed = True
            atexit.unregister(self.close)
            if self._watchdog is not None:
                self._watchdog.join(timeout=1)
            self._release()
            if self._on_close is not None:
                self._on_close()
