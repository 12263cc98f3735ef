"""hw_configs: the shipped files load; malformed ones are refused naming file and key; the emulated lab opens."""
import math
from pathlib import Path

import pytest

from firmware_bridge.config import ConfigError, load_lab, load_robot
from firmware_bridge.lab import open_lab

CONFIGS = Path(__file__).resolve().parents[1] / "hw_configs"


def test_the_example_lab_loads():
    lab = load_lab(CONFIGS / "example_lab" / "lab.toml")
    assert lab.name == "example-lab" and [r.id for r in lab.robots] == ["epuck-3", "epuck-7"]
    assert lab.start_poses[1][2] == pytest.approx(math.pi) and lab.robots[0].port == "/dev/rfcomm0"


def test_the_emulated_lab_opens_as_a_backend():
    from firmware_bridge.perception import TrackedProximity

    with open_lab(CONFIGS / "emulated_lab" / "lab.toml") as backend:
        assert backend.robot_ids == ("emu-0", "emu-1") and backend.perception == ("tracker", "tracker")
        with pytest.raises(RuntimeError, match="perception 'tracker' needs tracked poses"):
            backend.read_proximity()
        backend.tracked = TrackedProximity(2, (2.0, 2.0))          # the lab node feeds it from the bus
        t, poses = backend.emulated_world.poses()
        for i, pose in enumerate(poses):
            backend.tracked.update(i, t, pose)
        assert backend.read_proximity().shape == (2, 8)


def write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return path


ROBOT = """[robot]\nid = "r1"\nmodel = "e-puck1"\nmarker_id = 1\n[transport]\nkind = "serial"\nport = "/dev/x"\n"""


@pytest.mark.parametrize("text, key, why", [
    (ROBOT.replace('model = "e-puck1"', 'model = "e-puck9"'), "robot.model", "must be one of"),
    (ROBOT.replace("marker_id = 1", 'marker_id = "one"'), "robot.marker_id", "must be int"),
    (ROBOT.replace('port = "/dev/x"\n', ""), "transport.port", "missing"),
    (ROBOT + "[calibration]\naxle_m = 0.5\n", "calibration.axle_m", "between"),
    (ROBOT + "[calibration]\nir_baseline = [1, 2]\n", "calibration.ir_baseline", "8 integers"),
    (ROBOT + "[perception]\nsource = \"camera\"\n", "perception.source", "must be one of ir, tof, tracker"),
    (ROBOT + "[perception]\nshell = \"mirror\"\n", "perception.shell", "must be one of clear, skirt"),
    (ROBOT + "[calibration]\nir_partner_curve = [[0.01, 300]]\n", "calibration.ir_partner_curve", "at least 2"),
    (ROBOT + "[calibration]\nir_partner_threshold = 0\n", "calibration.ir_partner_threshold", "1..4095"),
    (ROBOT + "[calibration]\nir_baseline = [0, 0, 0, 0, 0, 0, 0, 4096]\n", "calibration.ir_baseline", "0..4095"),
    (ROBOT + "[calibration]\nir_baseline = [0, 0, 0, 0, 0, 0, 0, -1]\n", "calibration.ir_baseline", "0..4095"),
    (ROBOT + "[calibration]\nir_baseline = [0, 0, 0, 0, 0, 0, 0, 1.5]\n", "calibration.ir_baseline", "integers"),
    (ROBOT + "[calibration]\nir_offsets = [0, 0, 0, 0, 0, 0, 0, 0]\n", "calibration.ir_offsets", "renamed"),
    (ROBOT.replace('id = "r1"', 'id = "a/b"'), "robot.id", "without '/'"),
    ("robot = [", "", "not valid TOML"),
])
def test_malformed_robot_files_name_file_and_key(tmp_path, text, key, why):
    path = write(tmp_path, "robot.toml", text)
    with pytest.raises(ConfigError) as err:
        load_robot(path)
    assert str(path) in str(err.value) and key in str(err.value) and why in str(err.value)


def test_malformed_lab_files_name_file_and_key(tmp_path):
    write(tmp_path, "r.toml", ROBOT)
    base = 'robots = ["r.toml"]\n[lab]\nname = "x"\n[arena]\nwidth_m = 1.0\nheight_m = 1.0\n'
    cases = [
        (base.replace("width_m = 1.0", "width_m = -1.0"), "arena.width_m"),
        (base + '[[start_poses]]\nx = 5.0\ny = 0.5\nheading_deg = 0\n', "start_poses[0]"),
        (base.replace('robots = ["r.toml"]', 'robots = ["missing.toml"]'), "missing.toml: file not found"),
        (base.replace('robots = ["r.toml"]', 'robots = ["r.toml", "r.toml"]'), "unique"),
    ]
    for i, (text, key) in enumerate(cases):
        path = write(tmp_path, f"lab{i}.toml", text)
        with pytest.raises(ConfigError, match=key.replace("[", r"\[").replace("]", r"\]")):
            load_lab(path)
    with pytest.raises(ConfigError, match="file not found"):
        load_lab(tmp_path / "nope.toml")
