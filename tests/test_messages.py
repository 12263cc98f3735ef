"""Bus message codec: round trips, byte layout, malformed input."""
import struct

import numpy as np
import pytest

from controller.bus import messages as m


def test_round_trips_and_layout():
    raw = np.array([67, 80, 4095, 0, 1200, 300, 67, 68])
    data = m.encode(m.IR, 7, 12.5, raw)
    assert len(data) == 16 + 16 and data[:4] == b"EP\x01\x01"
    assert struct.unpack_from("<I", data, 4)[0] == 7 and struct.unpack_from("<d", data, 8)[0] == 12.5
    msg = m.decode(data, expect=m.IR)
    assert msg.seq == 7 and msg.t == 12.5 and np.array_equal(msg.array, raw)
    assert m.decode(m.encode(m.WHEELS, 1, 0.1, [-1000, 1000])).values == (-1000, 1000)
    assert m.decode(m.encode(m.POSE, 2, 0.2, [0.5, 0.25, -3.0])).values == (0.5, 0.25, -3.0)
    assert m.decode(m.encode(m.DA, 3, 0.3, [-0.5])).values == (-0.5,)
    assert m.decode(m.encode(m.EVENT, 2**32 + 5, 0.4, [2])).seq == 5


@pytest.mark.parametrize("data, why", [
    (b"EP\x01", "shorter than"),
    (b"XX\x01\x01" + bytes(12) + bytes(16), "bad magic"),
    (b"EP\x02\x01" + bytes(12) + bytes(16), "version 2"),
    (b"EP\x01\x09" + bytes(12), "unknown message type"),
    (m.encode(m.IR, 0, 0.0, [0] * 8)[:-1], "expected 32"),
])
def test_malformed_messages_are_rejected(data, why):
    with pytest.raises(m.MessageError, match=why):
        m.decode(data)


def test_wrong_type_and_unencodable_values():
    with pytest.raises(m.MessageError, match="expected a da message"):
        m.decode(m.encode(m.IR, 0, 0.0, [0] * 8), expect=m.DA)
    with pytest.raises(m.MessageError, match="ir message"):
        m.encode(m.IR, 0, 0.0, [0] * 7)
    with pytest.raises(m.MessageError, match="wheels message"):
        m.encode(m.WHEELS, 0, 0.0, [70000, 0])
