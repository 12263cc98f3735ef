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
SENSORS_TOF_OFFSET = 69            # uint16 mm, VL53L0X_get_dist_mm() (Asercom2.c case 0x8)
ACTUATORS_SIZE = 19
# 0xF7 byte 5 (Asercom2.c case 0x9): bit per red LED1/3/5/7, body, front; bytes 6..17: RGB LED2/4/6/8
RED_LED_BITS = {0: 0x01, 2: 0x02, 4: 0x04, 6: 0x08, 8: 0x10, 9: 0x20}
RGB_LEGACY_INTENSITY = 10          # e-puck2 e_led.c: legacy LEDs 1, 3, 5, 7 are the red of an RGB LED at 10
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


def actuators_request(left: int, right: int, leds: int = 0, rgb: bytes = bytes(12)) -> bytes:
    """e-puck2: wheel speeds (flags 0: speeds, obstacle avoidance off), LEDs and RGB, no sound.

    The firmware sets every LED from each packet (Asercom2.c case 0x9), so the caller passes
    the LED state it wants kept.
    """
    if not (0 <= leds <= 0x3F and len(rgb) == 12):
        raise ValueError(f"LED bits {leds!r} (0..0x3F) and 12 RGB bytes expected, got {len(rgb)}")
    return (bytes([SET_ACTUATORS, 0]) + struct.pack("<hh", int(left), int(right)) + bytes([leds]) + bytes(rgb)
            + bytes([0, END]))


class Epuck2Leds:
    """The LED part of the 0xF7 packet, changed by legacy LED numbers 0..9 (state 0 off, 1 on, 2 toggle)."""

    def __init__(self):
        self.bits, self.rgb = 0, bytearray(12)

    def set(self, led: int, state: int) -> None:
        led_request(led, state)                           # the same range check as the legacy command
        if led in RED_LED_BITS:
            bit = RED_LED_BITS[led]
            on = not self.bits & bit if state == 2 else state == 1
            self.bits = self.bits | bit if on else self.bits & ~bit
        else:                                             # 1, 3, 5, 7: the red channel of RGB LED (led-1)/2
            k = 3 * ((led - 1) // 2)
            on = not self.rgb[k] if state == 2 else state == 1
            self.rgb[k:k + 3] = bytes([RGB_LEGACY_INTENSITY if on else 0, 0, 0])


def sensors_request() -> bytes:
    return bytes([GET_SENSORS, END])


def parse_sensors_proximity(reply: bytes) -> np.ndarray:
    if len(reply) != SENSORS_SIZE:
        raise ProtocolError(f"sensors reply of {len(reply)} bytes, expected {SENSORS_SIZE}")
    return parse_proximity(reply[SENSORS_PROX_OFFSET: SENSORS_PROX_OFFSET + 16])


def steps_request() -> bytes:
    return bytes([GET_STEPS, END])


def steps_delta(before: int, after: int) -> int:
    """Steps moved between two counter readings, through the wrap of the 16-bit binary counters
    (either firmware sends ``n & 0xff, n >> 8``) and of e-puck2's 32-bit ASCII ones alike."""
    return (after - before + 32768) % 65536 - 32768


def parse_steps(reply: bytes) -> tuple[int, int]:
    if len(reply) != 4:
        raise ProtocolError(f"steps reply of {len(reply)} bytes, expected 4")
    return struct.unpack("<2h", reply)


def led_request(led: int, state: int) -> bytes:
    if not (0 <= led <= 9 and 0 <= state <= 2):
        raise ValueError(f"LED {led} state {state}: LEDs are 0..9, states 0 off, 1 on, 2 toggle")
    return bytes([SET_LED, led, state, END])


def parse_sensors_steps(reply: bytes) -> tuple[int, int]:
    if len(reply) != SENSORS_SIZE:
        raise ProtocolError(f"sensors reply of {len(reply)} bytes, expected {SENSORS_SIZE}")
    return struct.unpack_from("<2h", reply, SENSORS_STEPS_OFFSET)


def parse_sensors_tof(reply: bytes) -> int:
    """e-puck2's front time-of-flight distance in mm from the 0xF8 packet."""
    if len(reply) != SENSORS_SIZE:
        raise ProtocolError(f"sensors reply of {len(reply)} bytes, expected {SENSORS_SIZE}")
    return struct.unpack_from("<H", reply, SENSORS_TOF_OFFSET)[0]


def model_from_version(firmware: str) -> str | None:
    """"Version 1.x" is the e-puck1 sercom (Asercom.c), "Version 2.x" the e-puck2 one (Asercom2.c)."""
    words = firmware.split()
    for word, following in zip(words, words[1:]):
        if word.lower() == "version" and following[:2] in ("1.", "2."):
            return f"e-puck{following[0]}"
    return None


def parse_version(lines: list[bytes]) -> str:
    for line in lines:
        if line.startswith(b"v,"):
            return line[2:].strip().decode("ascii", "replace")
    raise ProtocolError(f"no version line in {lines!r}")


# ---- ASCII mode (epuck.md §1.2): "X,a,b\r" -> "x,...\r\n" ----------------------------------------
def ascii_request(letter: str, *args: int) -> bytes:
    return ",".join([letter, *(str(int(a)) for a in args)]).encode("ascii") + b"\r"


def ascii_fields(line: bytes, letter: str) -> list[str]:
    """The comma-separated fields after the reply letter; ProtocolError for anything else."""
    if not line.endswith(b"\r\n"):
        raise ProtocolError(f"reply {line[:40]!r} is not a complete line (lost bytes?)")
    try:
        text = line[:-2].decode("ascii")
    except UnicodeDecodeError:
        raise ProtocolError(f"reply {line[:40]!r} is not ASCII (garbled?)") from None
    if text.startswith("z,"):
        raise ProtocolError(f"the robot does not know command {letter!r}: {text[2:]!r}")
    head, *fields = text.split(",")
    if head != letter.lower():
        raise ProtocolError(f"reply {text[:40]!r} to {letter!r} should start with {letter.lower()!r}")
    return fields


def _ints(fields: list[str], what: str, lo: int, hi: int) -> list[int]:
    try:
        values = [int(f.strip()) for f in fields]
    except ValueError:
        raise ProtocolError(f"{what}: non-numeric field in {fields!r}") from None
    if any(not lo <= v <= hi for v in values):
        raise ProtocolError(f"{what}: value out of {lo}..{hi} in {values!r}")
    return values


def parse_ascii_ack(line: bytes, letter: str) -> None:
    """Set commands (D, L, S, P, ...) answer only their lower-case letter."""
    if ascii_fields(line, letter):
        raise ProtocolError(f"reply {line!r} to {letter!r} carries unexpected fields")


def parse_ascii_proximity(line: bytes) -> np.ndarray:
    """`n,v0,...,v7` (8 values over Bluetooth; the Gumstix/York firmwares send 10: the first 8 are ps0..ps7)."""
    fields = ascii_fields(line, "N")
    if len(fields) not in (8, 10):
        raise ProtocolError(f"proximity reply with {len(fields)} values, expected 8 (or 10)")
    values = _ints(fields, "proximity", -32768, 32767)[:8]
    return np.clip(np.array(values, dtype=np.int32), 0, 4095)


def parse_ascii_steps(line: bytes) -> tuple[int, int]:
    """`q,left,right`: the step counters, printed with %d: int16 on e-puck1, int32 on e-puck2
    (Asercom2.c ``sprintf(buffer, "q,%d,%d\\r\\n", ...)`` of motors.c's int32_t counts)."""
    fields = ascii_fields(line, "Q")
    if len(fields) != 2:
        raise ProtocolError(f"steps reply with {len(fields)} values, expected 2")
    left, right = _ints(fields, "steps", -2 ** 31, 2 ** 31 - 1)
    return left, right


CALIBRATION_LINES = 2    # "k, Starting calibration - ..." then, when done, "k, Calibration finished"


def parse_ascii_calibration(lines: list[bytes]) -> None:
    if len(lines) != CALIBRATION_LINES:
        raise ProtocolError(f"calibration: {len(lines)} reply lines, expected {CALIBRATION_LINES}")
    first, last = (",".join(ascii_fields(line, "K")).strip().lower() for line in lines)
    if not first.startswith("starting calibration") or not last.startswith("calibration finished"):
        raise ProtocolError(f"calibration replies {lines!r} are not start and finish")
