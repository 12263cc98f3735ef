"""An emulated e-puck2 Aseba node on python-can's ``virtual`` bus: real frames, a simulated body.

The node keeps a VM variable memory (315 words, the size of the e-puck2 main-processor layout:
59 described words + 256 free), answers GetVariables with Variables frames and applies
SetVariables silently (no acknowledgement, as the Aseba VM). It answers ListNodes with
NodePresent and GetNodeDescription with its description, one message after the other over
``description_s`` (about 0.4 s on a robot), and ignores GetDescription from a version-5 host
(aseba ``vm/vm.c`` lines 737-750). ``firmware="stock"`` describes exactly the variables of the
published firmware (``src/aseba_vm/skel_user.c``: no proximity, no motors: the bridge must refuse
it); ``"exposed"`` (default) adds ``prox.horizontal[8]``, ``motor.left.target`` and
``motor.right.target`` after ``gyro``, as the build in docs/firmware-bridge.md does; a list of
(name, size) pairs describes any other layout. Proximity words are refreshed from a simulated
e-puck (``sim_backend``) before each read; the motor targets (steps/s, clipped to the firmware's +-1100) drive it
in wall-clock time. Alone, the robot is in a 1 m arena; ``world``/``robot`` make it robot ``robot``
of an EmulatedWorld shared with other emulators (an emulated lab).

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

from controller.epuck import MOTOR_SPEED_LIMIT

from .. import aseba
from ..can_transport import DEFAULT_NODE_ID, PROX, MOTOR_LEFT, MOTOR_RIGHT
from .emulated_world import EmulatedWorld

VM_VARIABLES_SIZE = 59 + 256
E2_LIMIT = MOTOR_SPEED_LIMIT["e-puck2"]
# e-puck2_main-processor src/aseba_vm/skel_user.c vmDescription, in order (NUM_COLOR_LED = NB_AXIS = 3,
# VM_VARIABLES_ARG_SIZE = 32)
STOCK_VARIABLES = (("_id", 1), ("event.source", 1), ("event.args", 32), ("_fwversion", 2), ("_productId", 1),
                   ("led1", 1), ("led2", 3), ("led3", 1), ("led4", 3), ("led5", 1), ("led6", 3), ("led7", 1),
                   ("led8", 3), ("acc", 3), ("gyro", 3))
EXPOSED_VARIABLES = STOCK_VARIABLES + ((PROX, 8), (MOTOR_LEFT, 1), (MOTOR_RIGHT, 1))
LOCAL_EVENTS = ("new_imu", "button")            # skel_user.c localEvents
NATIVE_FUNCTIONS = ("_system.reboot", "_system.settings.read", "_system.settings.write", "settings.save",
                    "settings.erase", "clear_all_leds", "math.copy", "math.fill", "math.addscalar", "math.add",
                    "math.sub", "math.mul", "math.div", "math.min", "math.max", "math.clamp", "math.dot",
                    "math.stat", "math.argbounds", "math.sort", "math.muldiv", "math.atan2", "math.sin",
                    "math.cos", "math.rot2", "math.sqrt", "math.rand")   # skel_user.c + ASEBA_NATIVES_STD


def unique_channel(prefix: str = "epuck2-can") -> str:
    """A virtual-bus channel name no other test or emulator uses."""
    return f"{prefix}-{uuid.uuid4().hex}"


class CanEpuck2Emulator:
    def __init__(self, channel: str, node_id: int = DEFAULT_NODE_ID, seed: int = 0, firmware="exposed",
                 lose_replies: float = 0.0, garble: float = 0.0, delay_s: float = 0.0,
                 description_s: float = 0.4, world: EmulatedWorld | None = None, robot: int = 0,
                 interface: str = "virtual", bus_options: dict | None = None):
        self.channel, self.node_id = channel, node_id
        layout = {"stock": STOCK_VARIABLES, "exposed": EXPOSED_VARIABLES}.get(firmware, firmware)
        self.described = tuple(aseba.NamedVariableDescription(size, name) for name, size in layout)
        self.addresses = aseba.variable_addresses(self.described)
        self.description_s = description_s
        self.memory = np.zeros(VM_VARIABLES_SIZE, dtype=np.int16)
        self.memory[0] = node_id                                   # _id
        self.world = world or EmulatedWorld(1, (1.0, 1.0), [(0.5, 0.5, 0.0)], seed=seed)
        self.robot = robot
        self.body = self.world.sim     # read-only outside the world's lock: move it with world.place (its thread steps it)
        self.speeds = np.zeros(2)
        self.lose_replies, self.garble, self.delay_s = lose_replies, garble, delay_s
        self.received: Counter = Counter()     # message kinds handled, plus "malformed frames"
        self._lose_next = 0
        self._faults = np.random.default_rng(seed + 7919)         # the emulator's faults, not the robot's noise
        self._silent_until = 0.0
        self._reassembler = aseba.Reassembler()
        self._bus = can.Bus(interface=interface, channel=channel, ignore_config=True, **(bus_options or {}))
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"epuck2-can-emulator-{node_id}", daemon=True)
        self._thread.start()

    # ---- body -----------------------------------------------------------------------------
    def _apply_motor_targets(self) -> None:
        if MOTOR_LEFT not in self.addresses or MOTOR_RIGHT not in self.addresses:
            return                                          # a stock VM: writes land in free memory, nothing moves
        left, right = self.addresses[MOTOR_LEFT][0], self.addresses[MOTOR_RIGHT][0]
        self.speeds[:] = np.clip([self.memory[left], self.memory[right]], -E2_LIMIT, E2_LIMIT)
        self.world.set_speeds(self.robot, *self.speeds)

    def _refresh_proximity(self) -> None:
        if PROX in self.addresses:
            at = self.addresses[PROX][0]
            self.memory[at:at + 8] = self.world.proximity(self.robot)

    # ---- protocol -------------------------------------------------------------------------
    def _run(self) -> None:
        while not self._stop.is_set():
            frame = self._bus.recv(timeout=0.02)
            self.world.catch_up()                 # the body moves between frames too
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
        if isinstance(message, aseba.ListNodes):
            self.received["ListNodes"] += 1
            self._reply(aseba.NodePresent(aseba.PROTOCOL_VERSION))
        elif isinstance(message, aseba.GetNodeDescription) and message.dest == self.node_id:
            self.received["GetNodeDescription"] += 1
            self._describe()
        elif isinstance(message, aseba.OtherMessage) and message.type == aseba.GET_DESCRIPTION:
            self.received["GetDescription"] += 1               # version >= 5 host: ignored (vm.c 737-744)
        elif isinstance(message, aseba.GetVariables) and message.dest == self.node_id:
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

    def _describe(self) -> None:
        """AsebaSendDescription: the header, each variable, each local event, each native function."""
        messages = [aseba.Description("e-puck2", aseba.PROTOCOL_VERSION, 1536, 32, VM_VARIABLES_SIZE,
                                      len(self.described), len(LOCAL_EVENTS), len(NATIVE_FUNCTIONS)),
                    *self.described,
                    *(aseba.OtherMessage(aseba.LOCAL_EVENT_DESCRIPTION, bytes([len(e)]) + e.encode() + b"\0")
                      for e in LOCAL_EVENTS),
                    *(aseba.OtherMessage(aseba.NATIVE_FUNCTION_DESCRIPTION, bytes([len(n)]) + n.encode() + b"\0\0\0")
                      for n in NATIVE_FUNCTIONS)]
        for message in messages:
            self._reply(message)
            time.sleep(self.description_s / len(messages))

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
