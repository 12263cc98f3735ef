"""What real e-puck firmwares do that a tidy protocol does not (issue 12), against the emulator
that follows them (firmware_bridge/emulators/emulator.py; sources in docs/firmware-bridge.md)."""
from __future__ import annotations

import os
import struct
import time

import numpy as np
import pytest
import serial

from firmware_bridge import protocol as p
from firmware_bridge.backend import HardwareBackend
from firmware_bridge.cli import main, probe
from firmware_bridge.drivers import Driver
from firmware_bridge.emulators.emulator import Epuck1Emulator
from firmware_bridge.link import Epuck1Link, LinkError, ModelMismatch, no_version_reply

QUIET = 0.3          # shorter than the 0.5 s default: a pty has no Bluetooth latency


def wait_for(condition, seconds: float = 2.0) -> bool:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if condition():
            return True
        time.sleep(0.01)
    return False


@pytest.fixture
def emulators():
    made = []

    def make(**kwargs):
        made.append(Epuck1Emulator(**kwargs))
        return made[-1]
    yield make
    for emu in made:
        emu.stop()


def raw_port(emu) -> serial.Serial:
    port = serial.serial_for_url(emu.port, baudrate=115200, timeout=0.3)
    time.sleep(0.05)
    port.reset_input_buffer()                            # the banner
    return port


# ---- the emulator follows the firmware --------------------------------------------------------
def test_emulator_epuck1_has_no_actuators_packet_and_ignores_lone_zeros(emulators):
    emu = emulators(model="e-puck1")
    port = raw_port(emu)
    try:
        port.write(bytes(5) + p.actuators_request(500, 500))
        time.sleep(0.2)
        assert emu.speeds.tolist() == [0.0, 0.0]          # Asercom.c has no case 0x9: the robot stays put
        port.reset_input_buffer()
        port.write(b"V\r")
        assert port.read_until(b"\r\n").startswith(b"v,Version 1.")
        assert port.read_until(b"\r\n").startswith(b"HW version")
    finally:
        port.close()


def test_emulator_inside_an_unfinished_chain_skips_ascii_until_a_zero(emulators):
    emu = emulators(pending=bytes([p.GET_PROX]))
    port = raw_port(emu)
    try:
        port.write(b"\rV\r")
        assert port.read(64) == b""                       # positive bytes find no case inside a chain
        port.write(b"\x00")
        assert len(port.read(16)) == 16                   # the 0x00 closes it: the proximity reply
    finally:
        port.close()


def test_emulator_epuck2_counters_are_int32_in_ascii_and_low_16_bits_in_binary(emulators):
    emu = emulators(model="e-puck2", steps_at_start=100_000)
    port = raw_port(emu)
    try:
        port.write(b"Q\r")
        assert port.read_until(b"\r\n") == b"q,100000,100000\r\n"
        port.write(p.steps_request())
        assert struct.unpack("<2h", port.read(4)) == ((100_000 + 32768) % 65536 - 32768,) * 2
    finally:
        port.close()


def test_emulator_epuck2_actuators_packet_rewrites_every_led(emulators):
    emu = emulators(model="e-puck2")
    port = raw_port(emu)
    try:
        port.write(p.led_request(0, 1))
        assert wait_for(lambda: emu.leds[0] == 1)
        port.write(p.actuators_request(100, 100))         # LED byte 0: LED1 off again (Asercom2.c case 0x9)
        assert wait_for(lambda: emu.speeds[0] == 100)
        assert emu.leds[0] == 0
    finally:
        port.close()


# ---- 1. e-puck2 step counters are 32-bit --------------------------------------------------------
@pytest.mark.parametrize("protocol, start", [("ascii", 100_000), ("ascii", -3_000_000), ("binary", 32_740)])
def test_epuck2_probe_passes_with_counters_beyond_int16(emulators, protocol, start):
    emu = emulators(model="e-puck2", steps_at_start=start)
    result = probe(emu.port, 1.0, model="e-puck2", protocol=protocol)
    assert result["motor_test"]["ok"], result
    left, right = result["motor_test"]["steps_moved"]
    assert 30 < left < 90 and -90 < right < -30             # 200 steps/s for 0.3 s, through the wrap
    if protocol == "ascii":
        link = Epuck1Link(emu.port, quiet_s=QUIET)
        try:
            assert abs(Driver(link, "e-puck2", "ascii").steps()[0] - start) < 200
        finally:
            link.close()


# ---- 2. a connection dropped inside a binary chain ------------------------------------------------
@pytest.mark.parametrize("model, protocol, pending", [
    ("e-puck1", "binary", bytes([p.GET_PROX])),            # a read command sent, the terminator lost
    ("e-puck1", "ascii", bytes([p.SET_SPEED, 0x2C])),      # cut inside a wheel command's payload
    ("e-puck2", "binary", bytes([p.SET_ACTUATORS, 0, 0x2C, 0x01])),  # inside the 19-byte actuators packet
    ("e-puck2", "ascii", bytes([p.GET_SENSORS, p.GET_STEPS])),
])
def test_a_robot_left_inside_a_binary_chain_is_recovered_without_touching_it(emulators, model, protocol, pending):
    emu = emulators(model=model, pending=pending)
    with HardwareBackend([emu.port], model=model, protocol=protocol, watchdog_s=None, quiet_s=QUIET) as b:
        assert b.firmware[0].startswith(f"Version {model[-1]}.")
        assert b.read_proximity().shape == (1, 8)
        b.set_wheel_speeds([[150, 150]])
        assert wait_for(lambda: emu.speeds[0] == 150)
    assert wait_for(lambda: emu.speeds.tolist() == [0.0, 0.0])       # closing stopped the wheels


# ---- 3. binary replies have no framing -------------------------------------------------------------
@pytest.mark.parametrize("model", ["e-puck1", "e-puck2"])
def test_a_late_reply_is_discarded_and_counted_never_handed_on(emulators, model):
    emu = emulators(model=model, seed=3)
    link = Epuck1Link(emu.port, timeout=0.15, quiet_s=QUIET)
    driver = Driver(link, model, "binary")
    try:
        driver.set_speed(600, -600)                       # the counters change with every reply
        late = 0
        for k in range(12):
            if k % 3 == 0:
                emu.delay_next(0.3)                       # twice the timeout: arrives after the bridge gave up
                late += 1
            if k % 2:
                steps = driver.steps()
                sent = emu.last_reply
                expect = p.parse_sensors_steps(sent) if model == "e-puck2" else p.parse_steps(sent)
                assert steps == expect                    # the reply to this request, not a stale one
            else:
                prox = driver.proximity()
                sent = emu.last_reply
                expect = p.parse_sensors_proximity(sent) if model == "e-puck2" else p.parse_proximity(sent)
                assert prox.tolist() == expect.tolist()
                assert prox.max() < 4095                  # alone mid-arena: no phantom obstacle
        assert link.discarded >= late                     # each late reply cost its exchange (a loaded
        assert link.discards["short reply"] >= late       # machine may add a slow one of its own)
        assert link.discarded_bytes >= 4
    finally:
        driver.stop()
        link.close()


def test_bytes_waiting_before_a_request_are_discarded(emulators):
    emu = emulators(seed=4)
    link = Epuck1Link(emu.port, timeout=0.3, quiet_s=QUIET)
    driver = Driver(link)
    try:
        os.write(emu.master, struct.pack("<8h", *[4095] * 8))  # unrequested bytes: a reply from nowhere
        time.sleep(0.05)
        assert driver.proximity().max() < 4095
        assert link.discards["unrequested bytes before a request"] == 1
    finally:
        link.close()


# ---- 4. the wrong model ----------------------------------------------------------------------------
@pytest.mark.parametrize("robot, configured", [("e-puck1", "e-puck2"), ("e-puck2", "e-puck1")])
def test_the_wrong_model_is_refused_at_connect_naming_both(emulators, robot, configured, capsys):
    emu = emulators(model=robot)
    with pytest.raises(ModelMismatch, match=f"is an {robot} .* configured as an {configured}"):
        HardwareBackend([emu.port], model=configured, watchdog_s=None, quiet_s=QUIET)
    assert emu.speeds.tolist() == [0.0, 0.0]
    assert main(["probe", "--port", emu.port, "--model", configured]) == 1
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and robot in err and configured in err and "Traceback" not in err


# ---- 5. selectors: what probe says when nothing answers ----------------------------------------------
def test_probe_names_the_selectors_when_the_robot_does_not_answer(capsys):
    import pty
    master, slave = pty.openpty()
    try:
        assert main(["probe", "--port", os.ttyname(slave), "--timeout", "0.1"]) == 1
    finally:
        os.close(master)
        os.close(slave)
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "selector 3" in err and "e-puck1" in err
    assert "selector 0" in no_version_reply(b"", "e-puck2") and "selector 8" in no_version_reply(b"", "e-puck2")
    assert "demo selector" in no_version_reply(b"ch> ")     # bytes, but no sercom: another program runs


# ---- 6. e-puck2 LEDs survive wheel commands ------------------------------------------------------------
def test_epuck2_leds_are_kept_in_every_actuators_packet(emulators):
    emu = emulators(model="e-puck2")
    link = Epuck1Link(emu.port, quiet_s=QUIET)
    driver = Driver(link, "e-puck2", "binary")
    try:
        driver.set_led(0, 1)                               # a red LED
        driver.set_led(3, 1)                               # the red of an RGB LED
        driver.set_led(8, 1)                               # body
        driver.set_speed(200, 200)
        assert wait_for(lambda: emu.speeds[0] == 200)
        assert [int(emu.leds[i]) for i in (0, 3, 8)] == [1, 1, 1]
        driver.set_led(0, 2)                               # toggle off; the wheels keep their speed
        assert wait_for(lambda: emu.leds[0] == 0)
        assert emu.speeds[0] == 200 and emu.leds[3] == 1
    finally:
        driver.stop()
        link.close()


def test_epuck2_tof_is_read_from_the_sensors_packet(emulators):
    emu = emulators(model="e-puck2")                       # mid 1 m arena facing +x: the wall 0.5 m ahead
    link = Epuck1Link(emu.port, quiet_s=QUIET)
    try:
        assert abs(Driver(link, "e-puck2").tof_mm() - 465) < 5     # 0.5 m minus the sensor's 35 mm
    finally:
        link.close()
    assert np.isfinite(emu.world.tof_mm(0))


@pytest.mark.parametrize("model, limit", [("e-puck1", 1000), ("e-puck2", 1100)])
def test_emulator_clamps_speeds_at_its_firmwares_limit(emulators, model, limit):
    """e_motors.c clamps at +-1000, e-puck2's src/motors.c at MOTOR_SPEED_LIMIT 1100 (controller/epuck.py)."""
    emu = emulators(model=model)
    port = raw_port(emu)
    try:
        port.write(b"D,1500,-1500\r")
        assert wait_for(lambda: emu.speeds.tolist() == [limit, -limit]), emu.speeds
        port.write(b"D,900,-900\r")
        assert wait_for(lambda: emu.speeds.tolist() == [900, -900]), emu.speeds
    finally:
        port.close()
