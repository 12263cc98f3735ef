"""probe for both models and both protocols, its failures, and IR baseline calibration (TOML edit included)."""
import json
import shutil
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest

from firmware_bridge.backend import HardwareBackend
from firmware_bridge.calibrate import baseline, set_ir_baseline
from firmware_bridge.cli import main
from firmware_bridge.config import ConfigError, load_robot
from firmware_bridge.drivers import Driver
from firmware_bridge.emulators.emulator import Epuck1Emulator
from firmware_bridge.lab import open_lab
from firmware_bridge.link import Epuck1Link

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE_ROBOT = ROOT / "hw_configs" / "example_lab" / "robots" / "epuck-3.toml"


@pytest.mark.parametrize("model", ["e-puck1", "e-puck2"])
@pytest.mark.parametrize("protocol", ["binary", "ascii"])
def test_probe_both_models_both_protocols(model, protocol, capsys):
    emu = Epuck1Emulator(seed=2, model=model)
    try:
        assert main(["probe", "--port", emu.port, "--json", "--model", model, "--protocol", protocol]) == 0
        lines = capsys.readouterr().out.strip().splitlines()
        assert len(lines) == 1
        out = json.loads(lines[0])
        assert out["model"] == model and out["protocol"] == protocol
        assert "Version" in out["firmware"] and len(out["proximity"]) == 8
        assert all(isinstance(v, int) and 0 <= v <= 4095 for v in out["proximity"])
        left, right = out["motor_test"]["steps_moved"]
        assert out["motor_test"]["ok"] and left > 20 and right < -20     # 200 steps/s for 0.3 s: about 60
        assert emu.speeds.tolist() == [0.0, 0.0]
        proximity_command = ("ascii", "N") if protocol == "ascii" else \
            ("binary", "0xf8" if model == "e-puck2" else "N")
        assert emu.received[proximity_command] >= 1
        if protocol == "ascii":
            assert not any(kind == "binary" for kind, _ in emu.received)
    finally:
        emu.stop()


def test_probe_reports_wheels_that_do_not_turn(capsys):
    emu = Epuck1Emulator(seed=2, stuck_wheels=True)
    try:
        assert main(["probe", "--port", emu.port, "--json"]) == 1
        captured = capsys.readouterr()
        assert json.loads(captured.out)["motor_test"]["ok"] is False
        err = captured.err.strip()
        assert "\n" not in err and "did not turn" in err and "battery" in err
        assert emu.speeds.tolist() == [0.0, 0.0]
    finally:
        emu.stop()


def test_probe_exits_within_10_s_with_a_clear_message_when_the_link_drops():
    """The emulator drops the link after the version and proximity commands, in the middle of the probe."""
    emu = Epuck1Emulator(seed=2, drop_after=2)
    try:
        start = time.monotonic()
        done = subprocess.run([sys.executable, "-m", "firmware_bridge", "probe", "--port", emu.port, "--json"],
                              cwd=ROOT, capture_output=True, text=True, timeout=30)
        end = time.monotonic()
        assert emu.dropped_at is not None and start < emu.dropped_at < end
        after_drop = end - emu.dropped_at
        print(f"probe exit {after_drop:.2f} s after the drop ({end - start:.2f} s in all)")
        assert done.returncode == 1 and done.stdout == ""
        err = done.stderr.strip()
        assert "\n" not in err and "Traceback" not in err
        assert err.startswith("probe failed:") and "link lost" in err and "in range" in err
        assert after_drop < 10.0
    finally:
        emu.stop()


# ---- calibration ---------------------------------------------------------------------------------
def test_baseline_is_the_per_sensor_median():
    samples = np.tile(np.arange(8) * 10, (5, 1))
    samples[0] += 3000                                   # one sample with a hand in front: ignored
    assert baseline(samples) == list(range(0, 80, 10))
    with pytest.raises(ValueError):
        baseline(np.zeros((3, 7)))


VALUES = [1, 2, 3, 4, 5, 6, 7, 4095]


def test_the_key_is_replaced_in_place_keeping_comments_and_everything_else():
    text = EXAMPLE_ROBOT.read_text()
    out = set_ir_baseline(text, VALUES)
    old, new = text.splitlines(), out.splitlines()
    assert len(old) == len(new)
    changed = [(a, b) for a, b in zip(old, new) if a != b]
    assert len(changed) == 1
    assert changed[0][1] == "ir_baseline = [1, 2, 3, 4, 5, 6, 7, 4095]   # written by: python -m firmware_bridge " \
                            "calibrate --config <this file>"
    assert tomllib.loads(out)["calibration"]["ir_baseline"] == VALUES


@pytest.mark.parametrize("text, expect", [
    # key absent: added at the end of the table, before the next table and its blank line
    ('[calibration]\naxle_m = 0.05  # c\n\n[robot]\nid = "x"\n',
     '[calibration]\naxle_m = 0.05  # c\nir_baseline = [1, 2, 3, 4, 5, 6, 7, 4095]\n\n[robot]\nid = "x"\n'),
    # table absent: appended
    ('[robot]\nid = "x"', '[robot]\nid = "x"\n\n[calibration]\nir_baseline = [1, 2, 3, 4, 5, 6, 7, 4095]\n'),
    # a multi-line array with comments inside is replaced as a whole
    ('[calibration]\nir_baseline = [0, 0,  # left\n  0, 0, 0, 0,\n  0, 0]  # old\naxle_m = 0.05\n',
     '[calibration]\nir_baseline = [1, 2, 3, 4, 5, 6, 7, 4095]   # old\naxle_m = 0.05\n'),
    # CRLF files stay CRLF; a same-named key in another table is not touched
    ('[other]\r\nir_baseline = 1\r\n[calibration]\r\nir_baseline = []\r\n',
     '[other]\r\nir_baseline = 1\r\n[calibration]\r\nir_baseline = [1, 2, 3, 4, 5, 6, 7, 4095]\r\n'),
])
def test_the_text_edit_cases(text, expect):
    assert set_ir_baseline(text, VALUES) == expect


@pytest.mark.parametrize("text", ['calibration.axle_m = 0.05\n', 'calibration = { axle_m = 0.05 }\n',
                                  'calibration = 3\n', '[calibration\n'])
def test_files_that_cannot_be_edited_safely_are_refused(text):
    with pytest.raises(ConfigError):
        set_ir_baseline(text, VALUES, source="r.toml")


def test_calibrate_writes_the_median_into_the_robot_file(tmp_path, capsys):
    path = tmp_path / "epuck-3.toml"
    shutil.copy(EXAMPLE_ROBOT, path)
    before = path.read_text()
    emu = Epuck1Emulator(seed=11)
    try:
        emu._set_speed(300, 300)                          # calibrate stops the robot first
        assert main(["calibrate", "--config", str(path), "--port", emu.port, "--samples", "9"]) == 0
        assert emu.speeds.tolist() == [0.0, 0.0]
    finally:
        emu.stop()
    out = json.loads(capsys.readouterr().out)
    robot = load_robot(path)
    assert list(robot.ir_baseline) == out["ir_baseline"] and out["samples"] == 9
    assert all(40 <= v <= 200 for v in robot.ir_baseline)     # the emulated IR floor
    diff = [(a, b) for a, b in zip(before.splitlines(), path.read_text().splitlines()) if a != b]
    assert len(diff) == 1 and diff[0][0].startswith("ir_baseline") and "# written by" in diff[0][1]
    assert not list(tmp_path.glob(".*.tmp"))                  # the temp file was renamed, not left behind


def test_calibrate_errors_name_the_file(tmp_path, capsys):
    path = tmp_path / "r.toml"
    path.write_text(EXAMPLE_ROBOT.read_text().replace("/dev/rfcomm0", "emulated"))
    assert main(["calibrate", "--config", str(path)]) == 1
    err = capsys.readouterr().err.strip()
    assert str(path) in err and "transport.port" in err and "--port" in err and "\n" not in err


def test_the_baseline_is_subtracted_and_clipped_at_zero():
    emu = Epuck1Emulator(seed=12)
    try:
        link = Epuck1Link(emu.port)
        measured = baseline(np.stack([Driver(link).proximity() for _ in range(15)]))
        link.close()
        with HardwareBackend([emu.port], ir_baseline=[measured]) as b:
            readings = np.stack([b.read_proximity()[0] for _ in range(10)])
        assert readings.min() >= 0 and abs(readings.mean()) < 15    # about 0 with nothing in range
        with HardwareBackend([emu.port], ir_baseline=[[4095] * 8]) as b:
            assert b.read_proximity().tolist() == [[0] * 8]
        with pytest.raises(ValueError, match="ir_baseline"):
            HardwareBackend([emu.port], ir_baseline=[[5000] * 8])
    finally:
        emu.stop()


def test_open_lab_applies_each_robot_s_baseline(tmp_path):
    robot = ('[robot]\nid = "{id}"\nmodel = "e-puck1"\nmarker_id = {m}\n[transport]\nkind = "serial"\n'
             'port = "emulated"\n[calibration]\n{extra}')
    (tmp_path / "a.toml").write_text(robot.format(id="a", m=1, extra="ir_baseline = [4095, 4095, 4095, 4095, "
                                                                     "4095, 4095, 4095, 4095]\n"))
    (tmp_path / "b.toml").write_text(robot.format(id="b", m=2, extra=""))
    (tmp_path / "lab.toml").write_text('robots = ["a.toml", "b.toml"]\n[lab]\nname = "t"\n'
                                       '[arena]\nwidth_m = 1.0\nheight_m = 1.0\n')
    with open_lab(tmp_path / "lab.toml") as b:
        ir = b.read_proximity()
    assert ir[0].tolist() == [0] * 8 and ir[1].min() >= 40       # calibrated robot vs uncalibrated


def test_the_firmware_s_own_calibration_k_over_ascii():
    emu = Epuck1Emulator(seed=13)
    try:
        link = Epuck1Link(emu.port)
        driver = Driver(link, protocol="ascii")
        assert driver.proximity().min() >= 40
        driver.firmware_calibration()
        after = np.stack([driver.proximity() for _ in range(5)])
        assert after.mean() < 15 and emu.received["ascii", "K"] == 1
        driver.set_led(3, 1)
        assert emu.leds[3] == 1
        driver.stop()
        assert emu.leds.sum() == 0
        link.close()
    finally:
        emu.stop()
