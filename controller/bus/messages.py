"""Bus messages, version 1: compact little-endian binary records (documented byte for byte in docs/bus.md).

Every message starts with the same 16-byte header:

    offset 0  2 bytes  magic b"EP"
    offset 2  u8       version (1)
    offset 3  u8       message type (IR=1, WHEELS=2, POSE=3, DA=4, EVENT=5)
    offset 4  u32      sequence number (per publisher, wraps)
    offset 8  f64      time in seconds (simulation clock in lockstep, wall clock with real robots)

followed by the body of its type. Decoding checks magic, version, type and length and raises
MessageError with the reason; nothing is decoded from a malformed message. The neural state
(brain get/set) travels as a neural-state archive (docs/state-format.md), not as one of these.

controller/bus/messages.json describes these layouts, the binary requests, the replies and the error
codes for tools (``description()``); tests/test_bus_spec.py keeps it equal to the packers here.
"""
from __future__ import annotations

import json
import struct
from dataclasses import dataclass
from functools import cache
from importlib import resources

import numpy as np

MAGIC = b"EP"
VERSION = 1
HEADER = struct.Struct("<2sBBId")
IR, WHEELS, POSE, DA, EVENT = 1, 2, 3, 4, 5
BODIES = {
    IR: struct.Struct("<8H"),        # raw proximity counts ps0..ps7
    WHEELS: struct.Struct("<2h"),    # left, right steps/s (clipped to +-1000 by the robot)
    POSE: struct.Struct("<3d"),      # x, y (m), heading (rad)
    DA: struct.Struct("<d"),         # dopamine delivered
    EVENT: struct.Struct("<B"),      # response: 1 R, 2 L, 3 N (null)
}
NAMES = {IR: "ir", WHEELS: "wheels", POSE: "pose", DA: "da", EVENT: "event"}


@cache
def description() -> dict:
    """The machine-readable bus description shipped in the package (controller/bus/messages.json)."""
    return json.loads(resources.files(__package__).joinpath("messages.json").read_text(encoding="utf-8"))


class MessageError(ValueError):
    """A bus message that is malformed, of another version or of an unexpected type."""


@dataclass(frozen=True)
class Message:
    kind: int
    seq: int
    t: float
    values: tuple

    @property
    def array(self) -> np.ndarray:
        return np.asarray(self.values)


def encode(kind: int, seq: int, t: float, values) -> bytes:
    if kind not in BODIES:
        raise MessageError(f"unknown message type {kind}")
    values = tuple(np.asarray(values).ravel().tolist())
    try:
        body = BODIES[kind].pack(*values)
    except struct.error as exc:
        raise MessageError(f"{NAMES[kind]} message: {exc}") from None
    return HEADER.pack(MAGIC, VERSION, kind, seq & 0xFFFFFFFF, float(t)) + body


def unpack_header(data: bytes, header: struct.Struct, magic: bytes, version: int, what: str, error) -> tuple:
    """The fields of a ``header`` that starts with magic and version (this codec's and the tracker's
    detection frames'), or ``error`` naming what is wrong."""
    if len(data) < header.size:
        raise error(f"{what} of {len(data)} bytes is shorter than the {header.size}-byte header")
    fields = header.unpack_from(data)
    if fields[0] != magic:
        raise error(f"bad magic {fields[0]!r} (expected {magic!r})")
    if fields[1] != version:
        raise error(f"{what} version {fields[1]} is not supported (this toolkit speaks {version})")
    return fields


def decode(data: bytes, expect: int | None = None) -> Message:
    data = bytes(data)
    _, _, kind, seq, t = unpack_header(data, HEADER, MAGIC, VERSION, "message", MessageError)
    if kind not in BODIES:
        raise MessageError(f"unknown message type {kind}")
    if expect is not None and kind != expect:
        raise MessageError(f"expected a {NAMES[expect]} message, got {NAMES[kind]}")
    body = BODIES[kind]
    if len(data) != HEADER.size + body.size:
        raise MessageError(f"{NAMES[kind]} message has {len(data)} bytes, expected {HEADER.size + body.size}")
    return Message(kind, seq, t, body.unpack_from(data, HEADER.size))
