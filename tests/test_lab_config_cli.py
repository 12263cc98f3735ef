"""A lab config that cannot run is refused by `run pair|chain --lab` in one line naming file and key,
before any output folder is made or any node started."""
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
EMULATED = REPO / "hw_configs" / "emulated_lab"


def broken_lab(tmp_path, robot_edit=None, lab_edit=None) -> Path:
    lab = tmp_path / "lab"
    shutil.copytree(EMULATED, lab)
    if robot_edit:
        path = lab / "robots" / "emu-1.toml"
        path.write_text(robot_edit(path.read_text()))
    if lab_edit:
        path = lab / "lab.toml"
        path.write_text(lab_edit(path.read_text()))
    return lab / "lab.toml"


@pytest.mark.parametrize("experiment, robot_edit, lab_edit, expected", [
    ("pair", lambda t: t.replace("axle_m", "axle_mm"), None, "robots/emu-1.toml: calibration.axle_mm: unknown key"),
    ("pair", lambda t: t.replace("[calibration]\n", "[calibration]\nir_basline = [0, 0, 0, 0, 0, 0, 0, 0]\n"), None,
     "robots/emu-1.toml: calibration.ir_basline: unknown key"),
    ("pair", lambda t: t.replace("marker_id = 1", "marker_id = 0"), None,
     "lab.toml: robots[1]: emu-1.toml has the same marker_id (0) as emu-0.toml"),
    ("pair", None, lambda t: t[:t.rindex("[[start_poses]]")] + "[zenoh]\nmode = 'client'\n",
     "lab.toml: start_poses: 1 given for 2 robots"),
    ("pair", None, lambda t: t[:t.index("[[start_poses]]")] + "[zenoh]\nmode = 'client'\n",
     "lab.toml: start_poses: 0 given for 2 robots"),
    ("chain", None, lambda t: t.replace("x = 1.1725", "x = 0.86"), "lab.toml: start_poses[1]: (0.86, 1.0) overlaps"),
    ("chain", lambda t: t.replace('kind = "serial"', 'kind = "can"'), None,
     "robots/emu-1.toml: transport.kind: is 'can', but the lab's backend 'epuck1' drives e-puck1 robots over serial"),
])
def test_a_bad_lab_config_is_one_line_and_leaves_no_folder(tmp_path, experiment, robot_edit, lab_edit, expected):
    lab = broken_lab(tmp_path, robot_edit, lab_edit)
    out = tmp_path / "out"
    extra = ["--generations", "2"] if experiment == "chain" else []
    done = subprocess.run([sys.executable, "-m", "chains", "run", experiment, "--runs", "1", "--t-learn", "15s",
                           *extra, "--lab", str(lab), "--out", str(out), "--no-progress"],
                          cwd=REPO, capture_output=True, text=True, timeout=60)
    assert done.returncode != 0
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: --lab ") and expected in lines[0], done.stderr
    assert "Traceback" not in done.stderr + done.stdout
    assert not out.exists()


@pytest.mark.parametrize("flags, expected", [
    (["--zenoh-clients", "{dir}"], "--zenoh-clients needs --bus or --lab"),
    (["--bus", "--zenoh-clients", "{dir}"], "no client config experiment.json5, controller.json5, world.json5, "
                                            "observer.json5 (write them with python -m controller.bus.security lab-files"),
    (["--lab", str(EMULATED / "lab.toml"), "--zenoh-clients", "{dir}"], "no client config experiment.json5, "
                                                                        "controller.json5, lab.json5, tracker.json5"),
])
def test_a_bad_zenoh_clients_folder_is_one_line_and_leaves_no_folder(tmp_path, flags, expected):
    from chains.cli import main
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as err:
        main(["run", "pair", "--runs", "1", "--t-learn", "15s", "--no-progress", "--out", str(out),
              *[f.format(dir=tmp_path) for f in flags]])
    assert expected in str(err.value.code) and "\n" not in str(err.value.code)
    assert not out.exists()


def test_an_unreachable_secured_router_is_one_line(tmp_path):
    """Client configs that load, but no router answers: refused before any node is started."""
    from chains.cli import main
    from controller.bus.security import client_config_dict
    (tmp_path / "ca.crt").write_text("")
    for user in ("experiment", "controller", "world", "observer"):
        (tmp_path / f"{user}.json5").write_text(__import__("json").dumps(
            client_config_dict(["tls/127.0.0.1:9"], user, "pw", "ca.crt")))
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as err:
        main(["run", "pair", "--runs", "1", "--bus", "--zenoh-clients", str(tmp_path), "--out", str(out)])
    assert "the router does not let experiment in" in str(err.value.code) and not out.exists()


def test_a_node_given_a_bad_lab_or_zenoh_config_says_so_in_one_line(tmp_path):
    from chains.cli import main
    lab = broken_lab(tmp_path, robot_edit=lambda t: t.replace("marker_id = 1", "marker_id = 0"))
    for kind in ("robots", "tracker"):
        with pytest.raises(SystemExit) as err:
            main(["node", kind, "--lab", str(lab), "--connect", "tcp/127.0.0.1:9"])
        assert "same marker_id (0)" in str(err.value.code) and str(err.value.code).startswith("error: ")
    with pytest.raises(SystemExit) as err:
        main(["node", "observer", "--zenoh-config", str(tmp_path / "missing.json5")])
    message = str(err.value.code)
    assert message.startswith("error: ") and "missing.json5" in message and "\n" not in message


def test_resume_checks_the_lab_config_again(tmp_path):
    """A chain run's lab file broken after the run started: resume refuses it in one line, the run folder kept."""
    import json

    from chains.cli import main
    lab = broken_lab(tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    args = {"command": "run", "experiment": "chain", "runs": 1, "generations": 2, "t_learn": 15.0,
            "lab": str(lab), "out": str(out), "no_progress": True}
    (out / "run.json").write_text(json.dumps({"argv": [], "command_line": "", "args": args}))
    robot = lab.parent / "robots" / "emu-1.toml"
    robot.write_text(robot.read_text().replace("axle_m", "axle_mm"))
    with pytest.raises(SystemExit) as err:
        main(["resume", str(out)])
    message = str(err.value.code)
    assert message.startswith("error: --lab ") and "calibration.axle_mm: unknown key" in message, message
    assert sorted(p.name for p in out.iterdir()) == ["run.json"]
