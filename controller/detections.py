"""Marker detections from an overhead tracker, and their compact binary frame (docs/tracking.md).

A detection frame carries every marker seen in one camera image, little-endian:

    offset 0   2 bytes  magic b"ET" (e-puck tracker)
    offset 2   u8       version (1)
    offset 3   u8       n, the number of detections (0..255)
    offset 4   u32      frame sequence number (per camera, wraps)
    offset 8   f64      capture time in seconds (when the image was taken, not when it was sent)
    offset 16  n x 14 bytes, one per detection:
               u16 marker id, f32 x (m), f32 y (m), f32 heading (rad)

Positions are in the arena frame (metres), heading CCW from +x. Decoding checks magic,
version, exact length and that every number is finite, and raises DetectionError with the
reason; nothing is decoded from a malformed frame.
"""
from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from .bus.messages import unpack_header

MAGIC = b"ET"
VERSION = 1
HEADER = struct.Struct("<2sBBId")
RECORD = struct.Struct("<Hfff")
MAX_DETECTIONS = 255
MAX_MARKER_ID = 0xFFFF


class DetectionError(ValueError):
    """A detection frame that is malformed or of another version."""


@dataclass(frozen=True)
class Detection:
    marker_id: int
    x: float
    y: float
    heading: float
    t: float          # capture time, s


@dataclass(frozen=True)
class DetectionFrame:
    seq: int
    t: float
    detections: tuple     # Detection, ... (all with t = the frame's capture time)


def encode_frame(seq: int, t: float, markers) -> bytes:
    """``markers``: (marker_id, x, y, heading) tuples or Detections, all captured at ``t``."""
    markers = [(d.marker_id, d.x, d.y, d.heading) if isinstance(d, Detection) else tuple(d) for d in markers]
    if len(markers) > MAX_DETECTIONS:
        raise DetectionError(f"a frame holds at most {MAX_DETECTIONS} detections, got {len(markers)}")
    if not math.isfinite(t):
        raise DetectionError(f"capture time must be finite, got {t!r}")
    out = [HEADER.pack(MAGIC, VERSION, len(markers), seq & 0xFFFFFFFF, float(t))]
    for marker in markers:
        if len(marker) != 4:
            raise DetectionError(f"a detection is (marker_id, x, y, heading), got {marker!r}")
        marker_id, x, y, heading = marker
        if not (isinstance(marker_id, int) and 0 <= marker_id <= MAX_MARKER_ID):
            raise DetectionError(f"marker id must be an integer in 0..{MAX_MARKER_ID}, got {marker_id!r}")
        values = (float(x), float(y), float(heading))
        if not all(math.isfinite(v) and abs(v) < 3.0e38 for v in values):
            raise DetectionError(f"marker {marker_id}: x, y and heading must be finite float32 values, got {values}")
        out.append(RECORD.pack(marker_id, *values))
    return b"".join(out)


def decode_frame(data) -> DetectionFrame:
    data = bytes(data)
    _, _, n, seq, t = unpack_header(data, HEADER, MAGIC, VERSION, "detection frame", DetectionError)
    expected = HEADER.size + n * RECORD.size
    if len(data) != expected:
        raise DetectionError(f"detection frame with {n} detections has {len(data)} bytes, expected {expected}")
    if not math.isfinite(t):
        raise DetectionError(f"capture time is not finite ({t!r})")
    detections = []
    for k in range(n):
        marker_id, x, y, heading = RECORD.unpack_from(data, HEADER.size + k * RECORD.size)
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(heading)):
            raise DetectionError(f"detection {k} (marker {marker_id}) has a non-finite value: {(x, y, heading)}")
        detections.append(Detection(marker_id, x, y, heading, t))
    return DetectionFrame(seq, t, tuple(detections))
