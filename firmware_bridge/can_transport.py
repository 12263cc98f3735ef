"""CanEpuck2Backend: e-puck2s on a CAN bus, talking to their Aseba VM with python-can.

Each robot is an Aseba node (firmware: ``e-puck2/e-puck2_main-processor``, CAN1 at 1 Mbit/s,
11-bit ids, node id parameter default 42). The bridge is one more node on the bus (``host_id``)
and uses two Aseba debug messages (see ``aseba.py`` for their layout and sources):
GetVariables to read the 8 proximity words, SetVariables to write the two motor targets.

Assumed, not from sources (hence ``VariableMap``): the published firmware's VM description has
no proximity or motor variables (``src/aseba_vm/skel_user.c`` lists _id, event.source,
event.args[32], _fwversion[2], _productId, led1..led8, acc[3], gyro[3], then 256 free words), so
a robot needs a firmware build (or a script) that exposes ``prox[8]``, ``motor.left.target`` and
``motor.right.target`` in steps/s, copied to and from the hardware. The default addresses are
the first free words after gyro (59..66, 67, 68); change them to your build's.

Because SetVariables is never acknowledged, a wheel command is read back (``verify_writes``)
and re-sent when the robot does not hold it. Replies lost, malformed or of the wrong size are
retried; a node that stays silent is a ``LinkError`` naming the node and what was received.
"""
from __future__ import annotations

import atexit
import threading
import time
from collections import Counter
from dataclasses import dataclass

import can
import numpy as np

from controller.backend import IR_MAX_RAW, MAX_WHEEL_SPEED, N_IR, Backend

from . import aseba
from .backend import HardwareBackend, LinkError, close_robots

CAN_BITRATE = 1_000_000
DEFAULT_NODE_ID = 42          # e-puck2_main-processor aseba_node.c: parameter "id", default 42
DEFAULT_HOST_ID = 1


@dataclass(frozen=True)
class VariableMap:
    """Word addresses in the robot's Aseba VM (assumed defaults: see the module docstring)."""
    prox: int = 59                 # prox[0..7], ps0..ps7
    motor_left_target: int = 67
    motor_right_target: int = 68

    def __post_init__(self):
        for name in ("prox", "motor_left_target", "motor_right_target"):
            address = getattr(self, name)
            if not isinstance(address, int) or not 0 <= address <= 0xFFFF - N_IR:
                raise ValueError(f"VariableMap.{name} must be a word address 0..{0xFFFF - N_IR}, got {address!r}")
        prox = set(range(self.prox, self.prox + N_IR))
        if self.motor_left_target == self.motor_right_target or {self.motor_left_target,
                                                                   self.motor_right_target} & prox:
            raise ValueError(f"VariableMap addresses overlap: {self}")

    @property
    def motors_contiguous(self) -> bool:
        return self.motor_right_target == self.motor_left_target + 1


class AsebaCanLink:
    """Request/reply exchanges with Aseba nodes over one python-can bus; callers hold ``lock``."""

    def __init__(self, bus, host_id: int, timeout: float, retries: int, where: str):
        self.bus, self.host_id, self.timeout, self.retries, self.where = bus, host_id, timeout, retries, where
        self.reassembler = aseba.Reassembler()
        self.problems: Counter = Counter()     # what went wrong since the last successful read
        self.lock = threading.Lock()

    def send(self, message) -> None:
        for arbitration_id, data in aseba.fragment(aseba.encode(message), self.host_id):
            try:
                self.bus.send(can.Message(arbitration_id=arbitration_id, data=data, is_extended_id=False),
                              timeout=self.timeout)
            except can.CanError as exc:
                raise LinkError(f"{self.where}: cannot send: {exc}") from None

    def write(self, node: int, start: int, values) -> None:
        self.send(aseba.SetVariables(node, start, tuple(int(v) for v in values)))

    def read(self, nodes, start: int, length: int) -> dict[int, tuple[int, ...]]:
        """Each node's ``length`` words from ``start``; retried for the nodes that did not answer."""
        missing, got = set(nodes), {}
        for _ in range(self.retries + 1):
            self._drain()                                  # late replies to an earlier try would be mistaken
            for node in sorted(missing):
                self.send(aseba.GetVariables(node, start, length))
            deadline = time.monotonic() + self.timeout
            while missing:
                received = self._next_message(deadline)
                if received is None:
                    break
                node, message = received
                if node not in missing or not isinstance(message, aseba.Variables) or message.start != start:
                    continue
                if len(message.values) != length:
                    self.problems["replies of the wrong size"] += 1
                    continue
                got[node] = message.values
                missing.discard(node)
            if not missing:
                self.problems.clear()
                return got
        seen = ", ".join(f"{n} {what}" for what, n in sorted(self.problems.items())) or "nothing received"
        self.problems.clear()
        raise LinkError(f"{self.where}: no valid reply from Aseba node(s) {sorted(missing)} after "
                        f"{self.retries + 1} attempts of {self.timeout:g} s ({seen}); is each robot on the bus "
                        f"at {CAN_BITRATE // 1000} kbit/s with that node id?")

    def _recv(self, timeout: float):
        try:
            return self.bus.recv(timeout=timeout)
        except can.CanError as exc:
            raise LinkError(f"{self.where}: cannot receive: {exc}") from None

    def _drain(self) -> None:
        while self._recv(0.0) is not None:
            pass
        self.reassembler.reset()

    def _next_message(self, deadline: float):
        """The next whole (node, message) before ``deadline``, or None; bad frames are counted and skipped."""
        while (remaining := deadline - time.monotonic()) > 0:
            frame = self._recv(remaining)
            if frame is None:
                return None
            if frame.is_error_frame:
                self.problems["CAN error frames"] += 1
                continue
            dropped = self.reassembler.dropped_incomplete
            try:
                whole = self.reassembler.feed(frame.arbitration_id, frame.data, frame.is_extended_id,
                                              frame.is_remote_frame)
            except aseba.FramingError:
                self.problems["malformed frames"] += 1
                continue
            finally:
                self.problems["incomplete messages"] += self.reassembler.dropped_incomplete - dropped
            if whole is None:
                continue
            node, data = whole
            try:
                return node, aseba.decode(data)
            except aseba.AsebaError:
                self.problems["undecodable messages"] += 1


class CanEpuck2Backend(Backend):
    """e-puck2s reached as Aseba nodes ``node_ids`` on one CAN bus (registered as ``epuck2-can``).

    ``interface``/``channel`` go to ``can.Bus`` (``socketcan``/``can0`` for a USB-CAN adapter,
    ``virtual``/any name for the emulator); extra keyword arguments go there too.
    """

    name = "epuck2-can"
    capabilities = frozenset()
    unsupported = HardwareBackend.unsupported

    def __init__(self, node_ids=(DEFAULT_NODE_ID,), interface: str = "socketcan", channel="can0",
                 bitrate: int | None = CAN_BITRATE, ids=None, host_id: int = DEFAULT_HOST_ID,
                 variables: VariableMap | dict | None = None, timeout: float = 0.2, retries: int = 3,
                 watchdog_s: float | None = 1.0, verify_writes: bool = True, on_close=None,
                 ignore_config: bool = False, **bus_kwargs):
        self.node_ids = tuple(int(n) for n in node_ids)
        if not self.node_ids:
            raise ValueError("CanEpuck2Backend needs at least one node id")
        for node in (*self.node_ids, host_id):
            if not 0 <= node <= aseba.MAX_NODE_ID:
                raise ValueError(f"Aseba CAN node ids are 0..{aseba.MAX_NODE_ID}, got {node}")
        if len(set(self.node_ids)) != len(self.node_ids) or host_id in self.node_ids:
            raise ValueError(f"node ids must be distinct and differ from host_id {host_id}: {self.node_ids}")
        if watchdog_s is not None and not watchdog_s > 0:
            raise ValueError("watchdog_s must be > 0 or None")
        if not timeout > 0 or retries < 0:
            raise ValueError("timeout must be > 0 and retries >= 0")
        self._ids = tuple(ids or [f"node{n}" for n in self.node_ids])
        if len(self._ids) != len(self.node_ids):
            raise ValueError(f"{len(self._ids)} ids for {len(self.node_ids)} node ids")
        self.variables = VariableMap(**variables) if isinstance(variables, dict) else (variables or VariableMap())
        self.verify_writes = verify_writes
        where = f"CAN {interface}:{channel}"
        if bitrate is not None:
            bus_kwargs["bitrate"] = bitrate
        try:
            bus = can.Bus(interface=interface, channel=channel, ignore_config=ignore_config, **bus_kwargs)
        except (can.CanError, NotImplementedError, OSError, ValueError) as exc:   # NotImplementedError: unknown name
            raise LinkError(f"cannot open {where}: {exc}") from None
        self._link = AsebaCanLink(bus, host_id, timeout, retries, where)
        self._closed = False
        self._on_close = on_close
        try:
            self.read_proximity()                      # every node answers, or a LinkError names the silent ones
        except LinkError:
            bus.shutdown()
            raise
        self._t0 = time.monotonic()
        self._last_command = time.monotonic()
        self._moving = False
        self._watchdog = None
        atexit.register(self.close)                    # a normal interpreter exit stops the wheels too
        if watchdog_s is not None:
            self._watchdog_s = watchdog_s
            self._watchdog = threading.Thread(target=self._watch, name="epuck2-can-watchdog", daemon=True)
            self._watchdog.start()

    def _watch(self) -> None:
        """Stop the robots when no wheel command has come for watchdog_s (the VM keeps its targets)."""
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

    def read_proximity(self) -> np.ndarray:
        with self._link.lock:
            words = self._link.read(self.node_ids, self.variables.prox, N_IR)
        raw = np.array([words[node] for node in self.node_ids], dtype=np.int32)
        return np.clip(raw, 0, IR_MAX_RAW)      # a VM word is signed 16-bit; the contract is 0..4095

    def _read_targets(self, nodes) -> dict[int, tuple[int, int]]:
        v = self.variables
        if v.motors_contiguous:
            return self._link.read(nodes, v.motor_left_target, 2)
        left, right = self._link.read(nodes, v.motor_left_target, 1), self._link.read(nodes, v.motor_right_target, 1)
        return {node: left[node] + right[node] for node in nodes}

    def _write_targets(self, node: int, left: int, right: int) -> None:
        v = self.variables
        if v.motors_contiguous:
            self._link.write(node, v.motor_left_target, (left, right))
        else:
            self._link.write(node, v.motor_left_target, (left,))
            self._link.write(node, v.motor_right_target, (right,))

    def _send_speeds(self, speeds: np.ndarray) -> None:
        wanted = {node: (int(left), int(right))
                  for node, (left, right) in zip(self.node_ids, np.clip(np.rint(speeds), -MAX_WHEEL_SPEED,
                                                                          MAX_WHEEL_SPEED).astype(int))}
        with self._link.lock:
            for _ in range(self._link.retries + 1):
                for node, (left, right) in wanted.items():
                    self._write_targets(node, left, right)
                if not self.verify_writes:
                    return
                held = self._read_targets(wanted)
                wanted = {node: target for node, target in wanted.items() if held[node] != target}
                if not wanted:
                    return
        raise LinkError(f"{self._link.where}: Aseba node(s) {sorted(wanted)} did not take their wheel targets "
                        f"after {self._link.retries + 1} attempts")

    def _apply_wheel_speeds(self, speeds: np.ndarray) -> None:
        self._last_command = time.monotonic()
        self._moving = bool(np.any(speeds != 0))
        self._send_speeds(speeds)

    def time(self) -> float:
        return time.monotonic() - self._t0

    def advance(self, dt: float) -> None:
        if dt > 0:
            time.sleep(dt)

    def close(self) -> None:
        close_robots(self, self._link.bus.shutdown)    # wheels to zero (read back) before letting go
