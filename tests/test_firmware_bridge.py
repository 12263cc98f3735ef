"""The e-puck1 bridge against its emulator: protocol bytes, probe, faults."""
import json
import struct

import numpy as np
import pytest

from firmware_bridge import protocol as p
from firmware_bridge.backend import NO_RECONNECT, HardwareBackend, LinkError
from firmware_bridge.cli import main
from firmware_bridge.emulators.emulator import Epuck1Emulator


def test_protocol_bytes():
    assert p.speed_request(100, -100) == bytes([0xBC]) + struct.pack("<hh", 100, -100) + b"\x00"
    assert p.proximity_request() == b"\xb2\x00"
    assert p.parse_proximity(struct.pack("<8h", 1, 2, 3, -4, 5000, 6, 7, 8)).tolist() == [1, 2, 3, 0, 4095, 6, 7, 8]
    with pytest.raises(p.ProtocolError, match="15 bytes"):
        p.parse_proximity(b"\x00" * 15)


@pytest.fixture
def emulator():
    emu = Epuck1Emulator(seed=3)
    yield emu
    emu.stop()


def test_probe_prints_one_json_line_and_leaves_the_wheels_stopped(emulator, capsys):
    assert main(["probe", "--port", emulator.port, "--json"]) == 0
    out = json.loads(capsys.readouterr().out.strip())
    assert "Version" in out["firmware"] and len(out["proximity"]) == 8 and out["motor_test"]["ok"]
    assert emulator.speeds.tolist() == [0.0, 0.0]


def test_probe_failure_is_one_line_and_non_zero(tmp_path, capsys):
    assert main(["probe", "--port", str(tmp_path / "no-such-port"), "--timeout", "0.2"]) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("probe failed: cannot open") and "\n" not in err and "Traceback" not in err


def test_a_lost_first_command_is_survived():
    emu = Epuck1Emulator(seed=4, lose_first=True)
    try:
        b = HardwareBackend([emu.port], on_close=emu.stop)
        assert "Version" in b.firmware[0]
        assert b.read_proximity().shape == (1, 8)
        b.close()
    finally:
        emu.stop()


def test_readings_are_the_simulated_body_s(emulator):
    b = HardwareBackend([emulator.port])
    try:
        raw = b.read_proximity()[0]
        assert np.all(raw >= 50) and np.all(raw < 200)     # nothing near the robot: the IR floor with noise
    finally:
        b.close()


def test_a_silent_robot_is_a_link_error(tmp_path):
    import os
    import pty
    master, slave = pty.openpty()                         # a port where nobody answers
    try:
        with pytest.raises(LinkError, match="no answer to V.*selector 3"):
            HardwareBackend([os.ttyname(slave)], timeout=0.1)
    finally:
        os.close(master)
        os.close(slave)


def test_the_watchdog_stops_a_robot_that_hears_nothing(emulator):
    # 1 s, not less: on a loaded CI machine a set-then-read can itself take a few hundred ms
    b = HardwareBackend([emulator.port], watchdog_s=1.0, timeout=1.0)
    try:
        b.set_wheel_speeds([[300, 300]])
        b.read_proximity()
        assert emulator.speeds.tolist() == [300.0, 300.0]
        import time
        time.sleep(2.5)                                   # no wheel command for over two watchdog times
        b.read_proximity()
        assert emulator.speeds.tolist() == [0.0, 0.0]
        b.set_wheel_speeds([[200, 200]])                   # a new command drives again
        b.read_proximity()
        assert emulator.speeds.tolist() == [200.0, 200.0]
    finally:
        b.close()
    assert emulator.speeds.tolist() == [0.0, 0.0]          # close() stops the wheels


def test_epuck2_sercom_v2_bytes_and_emulated_robot():
    req = p.actuators_request(300, -300)
    assert len(req) == 21 and req[0] == 0xF7 and req[-1] == 0x00
    assert struct.unpack_from("<hh", req, 2) == (300, -300)
    reply = bytearray(103)
    struct.pack_into("<8h", reply, 37, *range(100, 108))
    assert p.parse_sensors_proximity(bytes(reply)).tolist() == list(range(100, 108))
    emu = Epuck1Emulator(seed=5, model="e-puck2")
    b = HardwareBackend([emu.port], model="e-puck2", on_close=emu.stop)
    try:
        assert b.firmware[0].startswith("Version 2.")
        b.set_wheel_speeds([[250, 250]])
        assert b.read_proximity().shape == (1, 8)
        assert emu.speeds.tolist() == [250.0, 250.0]
    finally:
        b.close()
    assert emu.speeds.tolist() == [0.0, 0.0]


def test_a_pause_is_survived_and_a_dropped_link_is_a_clear_error():
    import time
    emu = Epuck1Emulator(seed=8)
    b = HardwareBackend([emu.port], timeout=0.4, watchdog_s=None, reconnect=NO_RECONNECT)  # see test_bridge_faults
    try:
        emu.pause(0.3)
        assert b.read_proximity().shape == (1, 8)          # retried past the silence
        emu.drop()
        time.sleep(0.05)
        with pytest.raises(LinkError, match=emu.port):
            b.read_proximity()
    finally:
        b.close()                                           # closing a dead link does not raise


def test_a_slow_link_still_works():
    emu = Epuck1Emulator(seed=9, delay_s=0.05)
    b = HardwareBackend([emu.port], timeout=0.5, on_close=emu.stop)
    try:
        assert b.read_proximity().shape == (1, 8)
    finally:
        b.close()
