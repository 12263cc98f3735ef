"""Aseba messages and their CAN framing, as pure functions (no python-can here).

From the sources (read, not copied):

* ``aseba-community/aseba`` ``aseba/common/consts.h`` (``AsebaSystemMessagesTypes``):
  VARIABLES = 0x9005 (6th entry after DESCRIPTION = 0x9000), GET_VARIABLES = 0xA00B and
  SET_VARIABLES = 0xA00C (12th and 13th after GET_DESCRIPTION = 0xA000; BREAKPOINT_CLEAR_ALL
  is 0xA00A). ``ASEBA_MAX_INNER_PACKET_SIZE`` = 2 + 2 * 258 = 518 bytes.
* ``aseba/common/types.h``: the network protocol is little-endian 16-bit words.
* ``aseba/transport/buffer/vm-buffer.c`` and ``aseba/vm/vm.c`` (``AsebaVMDebugMessage``): a
  message on CAN is ``type`` then its words, with no length or source word (the source is the
  CAN node id, the length is the frames'): GetVariables = type, dest, start, length;
  SetVariables = type, dest, start, values...; Variables = type, start, values... . The VM
  answers GetVariables and never acknowledges SetVariables.
* ``aseba/transport/can/can-net.c``: 11-bit id = ``(frame_type << 8) | node_id``; a message of
  at most 8 bytes is one frame of type 0x3; a longer one is a first frame (0x1, 8 bytes),
  middle frames (0x0, 8 bytes) and a last frame (0x2, 1..8 bytes). Frames are grouped by
  source node when reassembled.
* ``e-puck2/e-puck2_main-processor`` ``src/aseba_vm/``: node id parameter default 42;
  ``aseba_can_interface.c`` ignores extended-id and RTR frames.

* Finding a node's variables (``consts.h``, ``vm/vm.c`` ``AsebaVMDebugMessage`` lines 737-750 and
  875, ``transport/buffer/vm-buffer.c`` ``AsebaSendDescription``, ``common/msg/msg.cpp``): the host
  sends ListNodes (0xA011, its protocol version), every node answers NodePresent (0x900C, version
  5); GetNodeDescription (0xA010: dest, version) makes that node send a Description (0x9000: name,
  protocol version, bytecode, stack and variable sizes, then the counts of named variables, local
  events and native functions), one NamedVariableDescription (0x9001: size, name) per variable,
  then the local event (0x9002) and native function (0x9003) descriptions. Strings are a length
  byte and the bytes. A version-5 node ignores the older GetDescription (0xA000) from a host that
  says version 5. Variables lie in the order described, each after the previous one
  (``compiler/compiler.cpp`` lines 70-78: ``freeVariableIndex += namedVariables[i].size``).

Our assumptions are here only:
frame sequences that can-net.c never produces (a short first or middle frame, an empty last
frame, a message over 518 bytes) are treated as malformed.
"""
from __future__ import annotations

import struct
from typing import NamedTuple

DESCRIPTION = 0x9000
NAMED_VARIABLE_DESCRIPTION = 0x9001
LOCAL_EVENT_DESCRIPTION = 0x9002
NATIVE_FUNCTION_DESCRIPTION = 0x9003
VARIABLES = 0x9005
NODE_PRESENT = 0x900C
GET_DESCRIPTION = 0xA000
GET_VARIABLES = 0xA00B
SET_VARIABLES = 0xA00C
GET_NODE_DESCRIPTION = 0xA010
LIST_NODES = 0xA011
PROTOCOL_VERSION = 5            # ASEBA_PROTOCOL_VERSION at the commit e-puck2_main-processor pins

MAX_MESSAGE_SIZE = 518          # ASEBA_MAX_INNER_PACKET_SIZE: type + 258 words
MAX_NODE_ID = 0xFF              # node id is the low byte of the 11-bit CAN id

FRAME_MIDDLE = 0x0
FRAME_FIRST = 0x1
FRAME_LAST = 0x2
FRAME_SINGLE = 0x3
FRAME_TYPE_NAMES = {FRAME_MIDDLE: "middle", FRAME_FIRST: "first", FRAME_LAST: "last", FRAME_SINGLE: "single"}


class AsebaError(ValueError):
    """A message that does not decode as the Aseba message it claims to be."""


class FramingError(ValueError):
    """A CAN frame that breaks Aseba's CAN framing (can-net.c)."""


# ---- messages -------------------------------------------------------------------------------
class GetVariables(NamedTuple):
    dest: int
    start: int
    length: int


class SetVariables(NamedTuple):
    dest: int
    start: int
    values: tuple[int, ...]


class Variables(NamedTuple):
    start: int
    values: tuple[int, ...]


class ListNodes(NamedTuple):
    version: int = PROTOCOL_VERSION


class NodePresent(NamedTuple):
    version: int


class GetNodeDescription(NamedTuple):
    dest: int
    version: int = PROTOCOL_VERSION


class Description(NamedTuple):
    name: str
    protocol_version: int
    bytecode_size: int
    stack_size: int
    variables_size: int
    n_variables: int
    n_local_events: int
    n_native_functions: int


class NamedVariableDescription(NamedTuple):
    size: int
    name: str


class OtherMessage(NamedTuple):
    """Any message type this bridge does not interpret (events, descriptions, states...)."""
    type: int
    payload: bytes


def _words(fmt: str, *values) -> bytes:
    try:
        return struct.pack("<" + fmt, *values)
    except struct.error as exc:
        raise AsebaError(f"value out of range for an Aseba word: {exc}") from None


def _string(text: str) -> bytes:
    data = text.encode("utf-8")
    if len(data) > 255:
        raise AsebaError(f"Aseba strings are at most 255 bytes, got {len(data)}")
    return bytes([len(data)]) + data


def _read_string(data: bytes, at: int, what: str) -> tuple[str, int]:
    if at >= len(data) or at + 1 + data[at] > len(data):
        raise AsebaError(f"{what}: string runs past the end of the message")
    end = at + 1 + data[at]
    return data[at + 1:end].decode("utf-8", "replace"), end


def encode(message) -> bytes:
    """The bytes of one Aseba message as it travels on CAN: type then little-endian words."""
    if isinstance(message, (ListNodes, NodePresent)):
        data = _words("2H", LIST_NODES if isinstance(message, ListNodes) else NODE_PRESENT, message.version)
    elif isinstance(message, GetNodeDescription):
        data = _words("3H", GET_NODE_DESCRIPTION, message.dest, message.version)
    elif isinstance(message, Description):
        data = (_words("H", DESCRIPTION) + _string(message.name)
                + _words("7H", *message[1:]))
    elif isinstance(message, NamedVariableDescription):
        data = _words("2H", NAMED_VARIABLE_DESCRIPTION, message.size) + _string(message.name)
    elif isinstance(message, GetVariables):
        data = _words("4H", GET_VARIABLES, message.dest, message.start, message.length)
    elif isinstance(message, SetVariables):
        data = _words(f"3H{len(message.values)}h", SET_VARIABLES, message.dest, message.start, *message.values)
    elif isinstance(message, Variables):
        data = _words(f"2H{len(message.values)}h", VARIABLES, message.start, *message.values)
    elif isinstance(message, OtherMessage):
        data = _words("H", message.type) + bytes(message.payload)
    else:
        raise TypeError(f"not an Aseba message: {message!r}")
    if len(data) > MAX_MESSAGE_SIZE:
        raise AsebaError(f"message of {len(data)} bytes exceeds Aseba's {MAX_MESSAGE_SIZE}-byte maximum")
    return data


def decode(data: bytes):
    """One message from its bytes; unknown types come back as OtherMessage."""
    data = bytes(data)
    if len(data) < 2:
        raise AsebaError(f"an Aseba message needs at least its 2-byte type, got {len(data)} byte(s)")
    if len(data) > MAX_MESSAGE_SIZE:
        raise AsebaError(f"message of {len(data)} bytes exceeds Aseba's {MAX_MESSAGE_SIZE}-byte maximum")
    (kind,) = struct.unpack_from("<H", data)
    payload = data[2:]
    if kind in _DECODERS:
        try:
            return _DECODERS[kind](payload)
        except struct.error:
            raise AsebaError(f"message 0x{kind:04X} of {len(payload)} payload bytes is too short") from None
    if kind not in (GET_VARIABLES, SET_VARIABLES, VARIABLES):
        return OtherMessage(kind, payload)
    name = {GET_VARIABLES: "GetVariables", SET_VARIABLES: "SetVariables", VARIABLES: "Variables"}[kind]
    if len(payload) % 2:
        raise AsebaError(f"{name} (0x{kind:04X}) payload of {len(payload)} bytes is not whole 16-bit words")
    n_words = len(payload) // 2
    if kind == GET_VARIABLES:
        if n_words != 3:
            raise AsebaError(f"GetVariables (0x{kind:04X}) needs 3 words (dest, start, length), got {n_words}")
        return GetVariables(*struct.unpack("<3H", payload))
    if kind == SET_VARIABLES:
        if n_words < 2:
            raise AsebaError(f"SetVariables (0x{kind:04X}) needs dest and start words, got {n_words} word(s)")
        dest, start = struct.unpack_from("<2H", payload)
        return SetVariables(dest, start, struct.unpack_from(f"<{n_words - 2}h", payload, 4))
    if n_words < 1:
        raise AsebaError(f"Variables (0x{kind:04X}) needs a start word")
    (start,) = struct.unpack_from("<H", payload)
    return Variables(start, struct.unpack_from(f"<{n_words - 1}h", payload, 2))


def _decode_description(payload: bytes) -> Description:
    name, at = _read_string(payload, 0, "Description")
    return Description(name, *struct.unpack_from("<7H", payload, at))


def _decode_variable(payload: bytes) -> NamedVariableDescription:
    (size,) = struct.unpack_from("<H", payload)
    return NamedVariableDescription(size, _read_string(payload, 2, "NamedVariableDescription")[0])


_DECODERS = {
    LIST_NODES: lambda b: ListNodes(*struct.unpack_from("<H", b)),
    NODE_PRESENT: lambda b: NodePresent(*struct.unpack_from("<H", b)),
    GET_NODE_DESCRIPTION: lambda b: GetNodeDescription(*struct.unpack_from("<2H", b)),
    DESCRIPTION: _decode_description,
    NAMED_VARIABLE_DESCRIPTION: _decode_variable,
}


def variable_addresses(variables) -> dict[str, tuple[int, int]]:
    """name -> (word address, size) of described variables, laid out in the order described."""
    addresses, at = {}, 0
    for variable in variables:
        addresses[variable.name] = (at, variable.size)
        at += variable.size
    return addresses


# ---- CAN framing ------------------------------------------------------------------------------
def can_id(frame_type: int, node_id: int) -> int:
    if frame_type not in FRAME_TYPE_NAMES:
        raise FramingError(f"frame type must be 0..3, got {frame_type}")
    if not 0 <= node_id <= MAX_NODE_ID:
        raise FramingError(f"Aseba CAN node id must be 0..{MAX_NODE_ID}, got {node_id}")
    return (frame_type << 8) | node_id


def split_can_id(arbitration_id: int) -> tuple[int, int]:
    """(frame type, node id) of an 11-bit id; a type other than 0..3 is a FramingError."""
    if not 0 <= arbitration_id <= 0x7FF:
        raise FramingError(f"CAN id 0x{arbitration_id:X} is not an 11-bit standard id")
    frame_type, node_id = arbitration_id >> 8, arbitration_id & 0xFF
    if frame_type not in FRAME_TYPE_NAMES:
        raise FramingError(f"CAN id 0x{arbitration_id:03X} (node {node_id}): frame type {frame_type} is not an "
                           f"Aseba frame type (0 middle, 1 first, 2 last, 3 single)")
    return frame_type, node_id


def fragment(message: bytes, node_id: int) -> list[tuple[int, bytes]]:
    """(arbitration id, data) frames carrying ``message`` from ``node_id``, in sending order."""
    message = bytes(message)
    if not 2 <= len(message) <= MAX_MESSAGE_SIZE:
        raise FramingError(f"an Aseba message is 2..{MAX_MESSAGE_SIZE} bytes, got {len(message)}")
    if len(message) <= 8:
        return [(can_id(FRAME_SINGLE, node_id), message)]
    chunks = [message[i:i + 8] for i in range(0, len(message), 8)]
    return ([(can_id(FRAME_FIRST, node_id), chunks[0])]
            + [(can_id(FRAME_MIDDLE, node_id), c) for c in chunks[1:-1]]
            + [(can_id(FRAME_LAST, node_id), chunks[-1])])


class Reassembler:
    """Frames in, whole messages out, one partial message per source node (as can-net.c).

    ``feed`` returns ``(node_id, message bytes)`` when a frame completes a message, else None.
    A frame that breaks the framing raises FramingError naming the node and the problem; the
    reassembler stays usable: the bad frame and that node's partial message are dropped. A valid
    first or single frame arriving while that node's message is unfinished (its last frame was
    lost) is kept; the unfinished message is dropped and counted in ``dropped_incomplete``.
    """

    def __init__(self):
        self._partial: dict[int, bytearray] = {}
        self.dropped_incomplete = 0

    def pending(self) -> dict[int, int]:
        """node id -> bytes received so far of its unfinished message."""
        return {node: len(buf) for node, buf in self._partial.items()}

    def reset(self) -> None:
        self._partial.clear()

    def feed(self, arbitration_id: int, data: bytes, is_extended_id: bool = False,
             is_remote_frame: bool = False) -> tuple[int, bytes] | None:
        if is_extended_id:
            raise FramingError(f"extended-id frame 0x{arbitration_id:X}: Aseba uses 11-bit ids only")
        if is_remote_frame:
            raise FramingError(f"remote (RTR) frame 0x{arbitration_id:03X}: Aseba does not use them")
        frame_type, node = split_can_id(arbitration_id)
        data = bytes(data)
        name = FRAME_TYPE_NAMES[frame_type]
        if len(data) > 8:
            raise FramingError(f"node {node}: {name} frame with {len(data)} data bytes (a CAN frame carries 8)")
        partial = self._partial.pop(node, None)
        if frame_type in (FRAME_SINGLE, FRAME_FIRST):
            if partial is not None:
                self.dropped_incomplete += 1
            if frame_type == FRAME_SINGLE:
                if len(data) < 2:
                    raise FramingError(f"node {node}: single frame of {len(data)} byte(s) cannot hold a message type")
                return node, data
            if len(data) != 8:
                raise FramingError(f"node {node}: first frame with {len(data)} bytes (must be 8)")
            self._partial[node] = bytearray(data)
            return None
        if partial is None:
            raise FramingError(f"node {node}: {name} frame without a first frame (the first was lost?)")
        if frame_type == FRAME_MIDDLE and len(data) != 8:
            raise FramingError(f"node {node}: middle frame with {len(data)} bytes (must be 8)")
        if frame_type == FRAME_LAST and not data:
            raise FramingError(f"node {node}: empty last frame")
        partial += data
        if len(partial) > MAX_MESSAGE_SIZE:
            raise FramingError(f"node {node}: message grew past Aseba's {MAX_MESSAGE_SIZE}-byte maximum")
        if frame_type == FRAME_LAST:
            return node, bytes(partial)
        self._partial[node] = partial
        return None
