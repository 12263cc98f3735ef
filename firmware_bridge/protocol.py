"""e-puck1 "advanced sercom" protocol (GCtronic standard firmware, selector 3): the bytes.

Source: shared reference epuck.md §1.2-1.3 (from GCtronic's Asercom.c).
Binary mode: a command byte is the negated ASCII letter (int8), commands are
chained and closed by 0x00, and the replies of all read commands come back
concatenated after the terminator; 16-bit values are little-endian.
ASCII mode: a line "X,args\\r", reply starting with the lower-case letter, ending "\\r\\n".
"""
from __future__ import annotations

import struct

import numpy as np


def command_byte(letter: str) -> int:
    return (-ord(letter)) & 0xFF


SET_SPEED = command_byte("D")      # 0xBC, payload int16 left, int16 right
GET_PROX = command_byte("N")       # 0xB2, reply 8 x int16
GET_STEPS = command_byte("Q")      # 0xAF, reply 2 x int16
SET_LED = command_byte("L")        # 0xB4, payload uint8 led, uint8 state
END = 0x00
# e-puck2 advanced sercom v2 (shared reference epuck.md §2.2)
SET_ACTUATORS = 0xF7               # -0x09, payload 19 bytes: flags, int16 left, int16 right, LEDs, RGB, sound
GET_SENSORS = 0xF8                 # -0x08, reply 103 bytes; proximity = 8 x int16 at offset 37
SENSORS_SIZE, SENSORS_PROX_OFFSET, SENSORS_STEPS_OFFSET = 103, 37, 79
PAYLOAD = {SET_SPEED: 4, SET_LED: 2, GET_PROX: 0, GET_STEPS: 0, SET_ACTUATORS: 19, GET_SENSORS: 0}
REPLY = {GET_PROX: 16, GET_STEPS: 4, SET_SPEED: 0, SET_LED: 0, SET_ACTUATORS: 0, GET_SENSORS: SENSORS_SIZE}
BANNER = b"\f\aWELCOME to the SerCom protocol on e-Puck\r\nthe EPFL education robot type \"H\" for help\r\n"


class ProtocolError(ValueError):
    """A reply that does not match the protocol."""


def speed_request(left: int, right: int) -> bytes:
    return struct.pack("<Bhh", SET_SPEED, int(left), int(right)) + bytes([END])


def proximity_request() -> bytes:
    return bytes([GET_PROX, END])


def parse_proximity(reply: bytes) -> np.ndarray:
    if len(reply) != 16:
        raise ProtocolError(f"proximity reply of {len(reply)} bytes, expected 16")
    return np.clip(np.array(struct.unpack("<8h", reply), dtype=np.int32), 0, 4095)


def actuators_request(left: int, right: int) -> bytes:
    """e-puck2: wheel speeds (flags 0: speeds, obstacle avoidance off), LEDs, RGB and sound off."""
    return bytes([SET_ACTUATORS, 0]) + struct.pack("<hh", int(left), int(right)) + bytes(14) + bytes([END])


def sensors_request() -> bytes:
    return bytes([GET_SENSORS, END])


def parse_sensors_proximity(reply: bytes) -> np.ndarray:
    if len(reply) != SENSORS_SIZE:
        raise ProtocolError(f"sensors reply of {len(reply)} bytes, expected {SENSORS_SIZE}")
    return parse_proximity(reply[SENSORS_PROX_OFFSET: SENSORS_PROX_OFFSET + 16])


def parse_version(lines: list[bytes]) -> str:
    for line in lines:
        if line.startswith(b"v,"):
            return line[2:].strip().decode("ascii", "replace")
    raise ProtocolError(f"no version line in {lines!r}")
