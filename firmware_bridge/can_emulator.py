"""An emulated e-puck2 Aseba node on python-can's ``virtual`` bus: real frames, a simulated body.

The node keeps a VM variable memory (315 words, the size of the e-puck2 main-processor layout:
59 native words + 256 free), answers GetVariables with Variables frames and applies
SetVariables silently (no acknowledgement, as the Aseba VM). Proximity words are refreshed
from a simulated e-puck (``sim_backend``) before each read; the motor targets (steps/s, clipped
to +-1000) drive it in wall-clock time. Addresses come from ``can_transport.VariableMap``.

Fault switches: ``lose_replies`` and ``garble`` (probability per reply), ``lose_next(n)``
(the next n replies are lost, for exact tests), ``delay_s`` (a slow node), ``pause(seconds)``
(the node ignores everything meanwhile) and ``drop()`` (the node leaves the bus). A garbled
reply has one frame dropped, truncated or given a frame type Aseba does not use, which is what
reaches software on CAN (the controller's CRC rejects flipped bits).
"""
from __future__ import annotations

import threading
import time
import uuid
from collections import Counter

import can
import numpy as np

from sim_backend.backend import SimBackend

from . import aseba
from .can_transport import DEFAULT_NODE_ID, VariableMap

VM_VARIABLES_SIZE = 59 + 256


def unique_channel(prefix: str = "epuck2-can") -> str:
    """A virtual-bus channel name no other test or emulator uses."""
    return f"{prefix}-{uuid.uuid4().hex}"


class CanEpuck2Emulator:
    def __init__(self, channel: str, node_id: int = DEFAULT_NODE_ID, seed: int = 0,
                 variables: VariableMap | None = None, lose_replies: float = 0.0, garble: float = 0.0,
                 delay_s: float = 0.0):
        self.channel, self.node_id = channel, node_id
        self.variables = variables or VariableMap()
        self.memory = np.zeros(VM_VARIABLES_SIZE, dtype=np.int16)
        self.memory[0] = node_id                                   # _id
        self.body = SimBackend(n_arenas=1, robots_per_arena=1, arena_size=(1.0, 1.0), seed=seed)
        self.body.place(0, (0.5, 0.5, 0.0))
        self.speeds = np.zeros(2)
        self.lose_replies, self.garble, self.delay_s = lose_replies, garble, delay_s
        self.received: Counter = Counter()     # message kinds handled, plus "malformed frames"
        self._lose_next = 0
        self._faults = np.random.default_rng(seed + 7919)         # the emulator's faults, not the robot's noise
        self._silent_until = 0.0
        self._reassembler = aseba.Reassembler()
        self._bus = can.Bus(interface="virtual", channel=channel, ignore_config=True)
        self._stop = threading.Event()
        self._t0 = time.monotonic()
        self._thread = threading.Thread(target=self._run, name=f"epuck2-can-emulator-{node_id}", daemon=True)
        self._thread.start()

    # ---- body -----------------------------------------------------------------------------
    def _catch_up(self) -> None:
        dt = self.body.world.physics_dt
        while self.body.time() + dt <= time.monotonic() - self._t0:
            self.body.advance(dt)

    def _apply_motor_targets(self) -> None:
        v = self.variables
        self.speeds[:] = np.clip([self.memory[v.motor_left_target], self.memory[v.motor_right_target]], -1000, 1000)
        self.body.set_wheel_speeds(self.speeds[None, :])

    def _refresh_proximity(self) -> None:
        self.memory[self.variables.prox:self.variables.prox + 8] = self.body.read_proximity()[0]

    # ---- protocol -------------------------------------------------------------------------
    def _run(self) -> None:
        while not self._stop.is_set():
            frame = self._bus.recv(timeout=0.02)
            self._catch_up()
            if frame is None or time.monotonic() < self._silent_until:
                continue
            try:
                whole = self._reassembler.feed(frame.arbitration_id, frame.data, frame.is_extended_id,
                                               frame.is_remote_frame)
            except aseba.FramingError:
                self.received["malformed frames"] += 1
                continue
            if whole is None:
                continue
            try:
                message = aseba.decode(whole[1])
            except aseba.AsebaError:
                self.received["undecodable messages"] += 1
                continue
            self._handle(message)

    def _in_memory(self, start: int, length: int) -> bool:
        return start + length <= VM_VARIABLES_SIZE

    def _handle(self, message) -> None:
        if isinstance(message, aseba.GetVariables) and message.dest == self.node_id:
            self.received["GetVariables"] += 1
            if not self._in_memory(message.start, message.length):
                self.received["out of bounds"] += 1                 # the VM would assert; we stay silent
                return
            self._refresh_proximity()
            values = self.memory[message.start:message.start + message.length]
            self._reply(aseba.Variables(message.start, tuple(int(x) for x in values)))
        elif isinstance(message, aseba.SetVariables) and message.dest == self.node_id:
            self.received["SetVariables"] += 1
            if not self._in_memory(message.start, len(message.values)):
                self.received["out of bounds"] += 1
                return
            self.memory[message.start:message.start + len(message.values)] = message.values
            self._apply_motor_targets()

    def _reply(self, message) -> None:
        frames = aseba.fragment(aseba.encode(message), self.node_id)
        if self._lose_next > 0:
            self._lose_next -= 1
            return
        if self._faults.random() < self.lose_replies:
            return
        if self._faults.random() < self.garble:
            frames = self._garbled(frames)
        if self.delay_s:
            time.sleep(self.delay_s)
        for arbitration_id, data in frames:
            self._bus.send(can.Message(arbitration_id=arbitration_id, data=data, is_extended_id=False))

    def _garbled(self, frames: list[tuple[int, bytes]]) -> list[tuple[int, bytes]]:
        frames = list(frames)
        k = int(self._faults.integers(len(frames)))
        arbitration_id, data = frames[k]
        fault = int(self._faults.integers(3))
        if fault == 0:
            del frames[k]
        elif fault == 1:
            frames[k] = (arbitration_id, data[:int(self._faults.integers(len(data)))])
        else:
            frames[k] = ((int(self._faults.integers(4, 8)) << 8) | self.node_id, data)
        return frames

    # ---- fault switches -------------------------------------------------------------------
    def lose_next(self, n: int) -> None:
        """The next ``n`` replies are not sent."""
        self._lose_next = n

    def pause(self, seconds: float) -> None:
        """The node ignores everything for ``seconds`` (what is sent meanwhile is lost)."""
        self._silent_until = time.monotonic() + seconds

    def drop(self) -> None:
        """The node leaves the bus for good (like a robot switched off)."""
        self.stop()

    def stop(self) -> None:
        if self._stop.is_set():
            return
        self._stop.set()
        self._thread.join(timeout=2)
        self._bus.shutdown()
