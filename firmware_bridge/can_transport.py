"""CanEpuck2Backend: e-puck2s on a CAN bus, talking to their Aseba VM with python-can.

Each robot is an Aseba node (firmware: ``e-puck2/e-puck2_main-processor``, CAN1 at 1 Mbit/s,
11-bit ids, node id parameter default 42, Aseba VM at selector 0 only: ``src/main.c``). The bridge
is one more node on the bus (``host_id``). At connect it asks the nodes what they have, as a
protocol-5 Aseba host does: ListNodes, then GetNodeDescription to each node, and takes the word
addresses of ``prox.horizontal`` (8 words), ``motor.left.target`` and ``motor.right.target`` from
the names (the Thymio's names). A node that does not describe them - the published firmware's VM
describes no proximity or motor variables (``src/aseba_vm/skel_user.c``) - is refused with an
error naming what is missing, before anything is written to it (its free memory may hold a
user's script). Then GetVariables reads the proximity words and SetVariables writes the targets.

Because SetVariables is never acknowledged, a wheel command is read back (``verify_writes``)
and re-sent when the robot does not hold it. Replies lost, malformed or of the wrong size are
retried; a node that stays silent is a ``LinkError`` naming the node and what was received.
"""
from __future__ import annotations

import threading
import time
from collections import Counter
from dataclasses import dataclass

import can
import numpy as np

from controller.backend import IR_MAX_RAW, MAX_WHEEL_SPEED, N_IR

from . import aseba
from .link import LinkError
from .robot_backend import RobotBackend

CAN_BITRATE = 1_000_000
DEFAULT_NODE_ID = 42          # e-puck2_main-processor aseba_node.c: parameter "id", default 42
DEFAULT_HOST_ID = 1
PROX, MOTOR_LEFT, MOTOR_RIGHT = "prox.horizontal", "motor.left.target", "motor.right.target"
REQUIRED = {PROX: N_IR, MOTOR_LEFT: 1, MOTOR_RIGHT: 1}      # name -> words
DESCRIPTION_TAIL = (aseba.LOCAL_EVENT_DESCRIPTION, aseba.NATIVE_FUNCTION_DESCRIPTION)
DESCRIBE_S = 2.0              # a description is dozens of messages over about 0.4 s
NOT_EXPOSED_HELP = ("the published e-puck2 firmware describes none of them; flash a build that adds them "
                    "(docs/firmware-bridge.md, 'Exposing the variables')")


@dataclass(frozen=True)
class VariableMap:
    """Word addresses in a robot's Aseba VM, from its description (``from_description``)."""
    prox: int                      # prox.horizontal[0..7], ps0..ps7
    motor_left_target: int
    motor_right_target: int

    @classmethod
    def from_description(cls, variables, where: str) -> "VariableMap":
        """The addresses of the required names; LinkError naming the missing or mis-sized ones."""
        addresses = aseba.variable_addresses(variables)
        missing = [name for name in REQUIRED if name not in addresses]
        if missing:
            raise LinkError(f"{where}: the Aseba VM does not expose {', '.join(missing)}; nothing was written; "
                            f"{NOT_EXPOSED_HELP}")
        wrong = [f"{name} has {addresses[name][1]} words, not {n}" for name, n in REQUIRED.items()
                 if addresses[name][1] != n]
        if wrong:
            raise LinkError(f"{where}: {'; '.join(wrong)}; nothing was written")
        return cls(addresses[PROX][0], addresses[MOTOR_LEFT][0], addresses[MOTOR_RIGHT][0])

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

    def list_nodes(self, nodes) -> None:
        """ListNodes until every node in ``nodes`` said NodePresent; LinkError naming the silent ones."""
        missing = set(nodes)
        for _ in range(self.retries + 1):
            self._drain()
            self.send(aseba.ListNodes())
            deadline = time.monotonic() + self.timeout
            while missing and (received := self._next_message(deadline)) is not None:
                if isinstance(received[1], aseba.NodePresent):
                    missing.discard(received[0])
            if not missing:
                return
        self.problems.clear()
        raise LinkError(f"{self.where}: Aseba node(s) {sorted(missing)} did not answer ListNodes after "
                        f"{self.retries + 1} attempts of {self.timeout:g} s; is each e-puck2 on, on selector 0 "
                        f"(the Aseba VM runs only there: e-puck2_main-processor src/main.c), with that node id "
                        f"and the bus at {CAN_BITRATE // 1000} kbit/s?")

    def describe(self, nodes, seconds: float = DESCRIBE_S) -> dict[int, list]:
        """Each node's named variables, from GetNodeDescription. The description is many messages
        (vm-buffer.c AsebaSendDescription); we wait for all of them, as the node is busy sending
        until the last one."""
        header, variables, others = {}, {node: [] for node in nodes}, dict.fromkeys(nodes, 0)
        self._drain()
        for node in nodes:
            self.send(aseba.GetNodeDescription(node))
        deadline = time.monotonic() + seconds

        def complete(node):
            h = header.get(node)
            return h is not None and len(variables[node]) >= h.n_variables and \
                others[node] >= h.n_local_events + h.n_native_functions
        while not all(complete(n) for n in nodes) and (received := self._next_message(deadline)) is not None:
            node, message = received
            if node not in variables:
                continue
            if isinstance(message, aseba.Description):
                header[node], variables[node], others[node] = message, [], 0
            elif isinstance(message, aseba.NamedVariableDescription) and node in header:
                variables[node].append(message)
            elif isinstance(message, aseba.OtherMessage) and message.type in DESCRIPTION_TAIL and node in header:
                others[node] += 1
        self.problems.clear()
        unfinished = [n for n in nodes if not complete(n)]
        if unfinished:
            got = ", ".join(f"node {n}: {len(variables[n])} of "
                            f"{header[n].n_variables if n in header else '?'} variables" for n in unfinished)
            raise LinkError(f"{self.where}: incomplete Aseba description after {seconds:g} s ({got}); "
                            f"is the bus overloaded or the node busy?")
        return variables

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


class CanEpuck2Backend(RobotBackend):
    """e-puck2s reached as Aseba nodes ``node_ids`` on one CAN bus (registered as ``epuck2-can``).

    ``interface``/``channel`` go to ``can.Bus`` (``socketcan``/``can0`` for a USB-CAN adapter,
    ``virtual``/any name for the emulator, ``serial`` and the channel ``emulate --can`` prints); extra
    keyword arguments go there too, and ``bus_options`` for those whose names are ours (``timeout``). Watchdog,
    clock, IR baseline and gain and perception ('ir' or 'tracker') are RobotBackend's.
    """

    name = "epuck2-can"

    def __init__(self, node_ids=(DEFAULT_NODE_ID,), interface: str = "socketcan", channel="can0",
                 bitrate: int | None = CAN_BITRATE, ids=None, host_id: int = DEFAULT_HOST_ID,
                 timeout: float = 0.2, retries: int = 3, describe_s: float = DESCRIBE_S,
                 watchdog_s: float | None = 1.0, verify_writes: bool = True, on_close=None,
                 ignore_config: bool = False, clock_scale: float = 1.0, ir_baseline=None, ir_gain=None,
                 perception=None, bus_options: dict | None = None, **bus_kwargs):
        self.node_ids = tuple(int(n) for n in node_ids)
        if not self.node_ids:
            raise ValueError("CanEpuck2Backend needs at least one node id")
        for node in (*self.node_ids, host_id):
            if not 0 <= node <= aseba.MAX_NODE_ID:
                raise ValueError(f"Aseba CAN node ids are 0..{aseba.MAX_NODE_ID}, got {node}")
        if len(set(self.node_ids)) != len(self.node_ids) or host_id in self.node_ids:
            raise ValueError(f"node ids must be distinct and differ from host_id {host_id}: {self.node_ids}")
        if not timeout > 0 or retries < 0:
            raise ValueError("timeout must be > 0 and retries >= 0")
        super().__init__(ids or [f"node{n}" for n in self.node_ids], len(self.node_ids), watchdog_s=watchdog_s,
                         on_close=on_close, clock_scale=clock_scale, ir_baseline=ir_baseline, ir_gain=ir_gain,
                         perception=perception)
        self.verify_writes = verify_writes
        where = f"CAN {interface}:{channel}"
        if bitrate is not None:
            bus_kwargs["bitrate"] = bitrate
        bus_kwargs.update(bus_options or {})     # options whose names are also ours, e.g. the serial interface's timeout
        try:
            bus = can.Bus(interface=interface, channel=channel, ignore_config=ignore_config, **bus_kwargs)
        except (can.CanError, NotImplementedError, OSError, ValueError) as exc:   # NotImplementedError: unknown name
            raise LinkError(f"cannot open {where}: {exc}") from None
        self._link = AsebaCanLink(bus, host_id, timeout, retries, where)
        try:
            self._link.list_nodes(self.node_ids)
            described = self._link.describe(self.node_ids, describe_s)
            self.variables = {node: VariableMap.from_description(described[node], f"{where} node {node}")
                              for node in self.node_ids}
            self._read_sensors()                       # every node answers, or a LinkError names the silent ones
        except LinkError:
            bus.shutdown()
            raise
        self._start()

    def _by_layout(self, nodes):
        """(VariableMap, nodes) groups: nodes built alike are read in one exchange."""
        groups: dict[VariableMap, list[int]] = {}
        for node in nodes:
            groups.setdefault(self.variables[node], []).append(node)
        return groups.items()

    def _read_sensors(self):
        words = {}
        with self._link.lock:
            for v, nodes in self._by_layout(self.node_ids):
                words.update(self._link.read(nodes, v.prox, N_IR))
        raw = np.array([words[node] for node in self.node_ids], dtype=np.int32)
        return np.clip(raw, 0, IR_MAX_RAW), {}   # a VM word is signed 16-bit; the contract is 0..4095

    def _read_targets(self, nodes) -> dict[int, tuple[int, int]]:
        held = {}
        for v, group in self._by_layout(nodes):
            if v.motors_contiguous:
                held.update(self._link.read(group, v.motor_left_target, 2))
                continue
            left, right = self._link.read(group, v.motor_left_target, 1), self._link.read(group, v.motor_right_target, 1)
            held.update({node: left[node] + right[node] for node in group})
        return held

    def _write_targets(self, node: int, left: int, right: int) -> None:
        v = self.variables[node]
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

    def _release(self) -> None:
        with self._link.lock:                          # not under a watchdog attempt still retrying
            self._link.bus.shutdown()
