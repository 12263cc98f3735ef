"""hw_configs: the shipped files load; malformed ones are refused naming file and key; the emulated lab opens."""
import math
from pathlib import Path

import pytest

from firmware_bridge.config import ConfigError, load_lab, load_robot
from firmware_bridge.lab import load_runnable_lab, open_lab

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
    (ROBOT.replace("marker_id = 1", 'marker_id = "one"'), "robot.marker_id", "must be int, got str 'one'"),
    (ROBOT.replace("marker_id = 1", "marker_id = true"), "robot.marker_id", "must be int, got bool"),
    (ROBOT.replace("marker_id = 1", "marker_id = -1"), "robot.marker_id", "must be int >= 0, got -1"),
    (ROBOT.replace('port = "/dev/x"\n', ""), "transport.port", "missing"),
    (ROBOT.replace('port = "/dev/x"', 'port = ""'), "transport.port", "length >= 1, got ''"),
    (ROBOT + "[calibration]\naxle_m = 0.5\n", "calibration.axle_m", "between 0.03 and 0.08, got 0.5"),
    (ROBOT + "[calibration]\naxle_m = nan\n", "calibration.axle_m", "between 0.03 and 0.08, got nan"),
    (ROBOT + "[calibration]\nir_baseline = [1, 2]\n", "calibration.ir_baseline", "must be 8 integers in 0..4095, got [1, 2]"),
    (ROBOT + "[calibration]\nir_baseline = [0, 0, 0, 0, 0, 0, 0, 4096]\n", "calibration.ir_baseline", "0..4095"),
    (ROBOT + "[calibration]\nir_baseline = [0, 0, 0, 0, 0, 0, 0, -1]\n", "calibration.ir_baseline", "0..4095"),
    (ROBOT + "[calibration]\nir_baseline = [0, 0, 0, 0, 0, 0, 0, 1.5]\n", "calibration.ir_baseline", "integers"),
    (ROBOT + "[perception]\nsource = \"camera\"\n", "perception.source", "must be one of ir, tof, tracker"),
    (ROBOT + "[perception]\nshell = \"mirror\"\n", "perception.shell", "must be one of clear, skirt"),
    (ROBOT + "[perception]\nsorce = \"ir\"\n", "perception.sorce", "unknown key"),
    (ROBOT + "[calibration]\nir_partner_curve = [[0.01, 300]]\n", "calibration.ir_partner_curve", "at least 2"),
    (ROBOT + "[calibration]\nir_partner_curve = [[0.01, 300], [1.5, 2]]\n", "calibration.ir_partner_curve", "gap 0..1 m"),
    (ROBOT + "[calibration]\nir_partner_threshold = 0\n", "calibration.ir_partner_threshold", "1..4095"),
    (ROBOT + "[calibration]\nir_offsets = [0, 0, 0, 0, 0, 0, 0, 0]\n", "calibration.ir_offsets", "renamed"),
    # a misspelt key is an error, not silently ignored (the robot would run uncalibrated without a word)
    (ROBOT + "[calibration]\nir_basline = [0, 0, 0, 0, 0, 0, 0, 0]\n", "calibration.ir_basline", "unknown key"),
    (ROBOT.replace("[transport]", "colour = 'red'\n[transport]"), "robot.colour", "unknown key"),
    (ROBOT + "[calibrations]\n", "calibrations", "unknown key"),
    (ROBOT.replace('id = "r1"', 'id = "a/b"'), "robot.id", "without '/'"),
    ("robot = [", "", "not valid TOML"),
])
def test_malformed_robot_files_name_file_and_key(tmp_path, text, key, why):
    path = write(tmp_path, "robot.toml", text)
    with pytest.raises(ConfigError) as err:
        load_robot(path)
    assert str(path) in str(err.value) and key in str(err.value) and why in str(err.value)


def pose(x, y=0.5):
    return f"[[start_poses]]\nx = {x}\ny = {y}\nheading_deg = 0\n"


LAB = 'robots = ["r.toml", "r2.toml"]\n[lab]\nname = "x"\n[arena]\nwidth_m = 1.0\nheight_m = 1.0\n'
TWO_POSES = pose(0.3) + pose(0.7)


@pytest.mark.parametrize("text, message", [
    (LAB.replace("width_m = 1.0", "width_m = -1.0") + TWO_POSES, "lab.toml: arena.width_m: must be a number between 0.2 and 20, got -1.0"),
    (LAB.replace("height_m = 1.0", "height_m = 1.0\ncorners_px = [[1, 2]]") + TWO_POSES, "lab.toml: arena.corners_px: must be 4 [x, y]"),
    (LAB + pose(5.0) + pose(0.7), "lab.toml: start_poses[0]: (5.0, 0.5) puts the robot"),
    (LAB + pose(0.01) + pose(0.7), "lab.toml: start_poses[0]: (0.01, 0.5) puts the robot (radius 0.0355 m) outside"),
    (LAB.replace('"r2.toml"', '"missing.toml"') + TWO_POSES, "missing.toml: file not found"),
    (LAB.replace('"r2.toml"', '"r.toml"') + TWO_POSES, "lab.toml: robots[1]: r.toml has the same id ('r1') as r.toml"),
    (LAB.replace('"r2.toml"', '"same-marker.toml"') + TWO_POSES, "lab.toml: robots[1]: same-marker.toml has the same marker_id (1)"),
    (LAB.replace('"r2.toml"', '"same-port.toml"') + TWO_POSES, "robots[1]: same-port.toml has the same transport.port ('/dev/x')"),
    (LAB + pose(0.3), "lab.toml: start_poses: 1 given for 2 robots"),
    (LAB + pose(0.3) + pose(0.35), "lab.toml: start_poses[1]: (0.35, 0.5) overlaps start_poses[0] (0.3, 0.5)"),
    (LAB + TWO_POSES + '[zenoh]\nconect = ["tcp/1.2.3.4:7447"]\n', "lab.toml: zenoh.conect: unknown key"),
    (LAB.replace("[lab]", "robot = 'r.toml'\n[lab]") + TWO_POSES, "lab.toml: robot: unknown key"),
    (LAB + TWO_POSES + "[[start_poses]]\nx = 0.5\ny = 0.8\nheading = 0\n", "lab.toml: start_poses[2].heading: unknown key"),
    (LAB + TWO_POSES + "[zenoh]\nmode = 'server'\n", "lab.toml: zenoh.mode: must be one of client, peer, router, got 'server'"),
    (LAB.replace('robots = ["r.toml", "r2.toml"]', "robots = []") + TWO_POSES, "lab.toml: robots: must be array of length >= 1"),
    (LAB.replace('"r2.toml"', '""') + TWO_POSES, "lab.toml: robots[1]: must be str of length >= 1, got ''"),
])
def test_malformed_lab_files_name_file_and_key(tmp_path, text, message):
    write(tmp_path, "r.toml", ROBOT)
    write(tmp_path, "r2.toml", ROBOT.replace('"r1"', '"r2"').replace("marker_id = 1", "marker_id = 2")
          .replace("/dev/x", "/dev/y"))
    write(tmp_path, "same-marker.toml", ROBOT.replace('"r1"', '"r3"').replace("/dev/x", "/dev/z"))
    write(tmp_path, "same-port.toml", ROBOT.replace('"r1"', '"r4"').replace("marker_id = 1", "marker_id = 4"))
    path = write(tmp_path, "lab.toml", text)
    with pytest.raises(ConfigError) as err:
        load_lab(path)
    assert message in str(err.value) and "\n" not in str(err.value)
    assert str(err.value).startswith(str(tmp_path))


def test_a_good_lab_loads_and_emulated_robots_may_share_the_port_name(tmp_path):
    write(tmp_path, "r.toml", ROBOT.replace("/dev/x", "emulated"))
    write(tmp_path, "r2.toml", ROBOT.replace('"r1"', '"r2"').replace("marker_id = 1", "marker_id = 2")
          .replace("/dev/x", "emulated"))
    lab = load_lab(write(tmp_path, "lab.toml", LAB + TWO_POSES))
    assert [r.port for r in lab.robots] == ["emulated", "emulated"] and len(lab.start_poses) == 2


def test_a_lab_run_needs_a_start_pose_per_robot(tmp_path):
    write(tmp_path, "r.toml", ROBOT.replace("/dev/x", "emulated"))
    write(tmp_path, "r2.toml", ROBOT.replace('"r1"', '"r2"').replace("marker_id = 1", "marker_id = 2")
          .replace("/dev/x", "emulated"))
    path = write(tmp_path, "lab.toml", LAB)
    assert load_lab(path).start_poses == ()          # opening the robots needs none (calibration, probing)
    with pytest.raises(ConfigError, match="lab.toml: start_poses: 0 given for 2 robots"):
        load_runnable_lab(path, episodes=True)


def test_a_missing_lab_file_is_named(tmp_path):
    with pytest.raises(ConfigError, match="file not found"):
        load_lab(tmp_path / "nope.toml")


def test_perception_and_partner_calibration_load(tmp_path):
    path = write(tmp_path, "r.toml", ROBOT + "[calibration]\nir_partner_curve = [[0, 300], [0.02, 100.5]]\n"
                 "ir_partner_threshold = 90\n[perception]\nsource = \"tof\"\nshell = \"skirt\"\n")
    robot = load_robot(path)
    assert (robot.perception, robot.shell, robot.ir_partner_threshold) == ("tof", "skirt", 90)
    assert robot.ir_partner_curve == ((0.0, 300.0), (0.02, 100.5))
    plain = load_robot(write(tmp_path, "plain.toml", ROBOT))
    assert (plain.perception, plain.shell, plain.ir_partner_curve, plain.ir_partner_threshold) == ("ir", "clear", None, None)
