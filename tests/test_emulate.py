"""`python -m firmware_bridge emulate`: an emulated robot in another process, reached at the port it prints."""
import json
import re
import queue
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from firmware_bridge.cli import main

REPO = Path(__file__).resolve().parents[1]


def start_emulate(*flags):
    """The emulate process and the two lines it printed before waiting for Ctrl-C."""
    proc = subprocess.Popen([sys.executable, "-m", "firmware_bridge", "emulate", *flags], cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines = queue.Queue()
    threading.Thread(target=lambda: [lines.put(line.strip()) for line in proc.stdout], daemon=True).start()
    try:
        return proc, [lines.get(timeout=60) for _ in range(2)]
    except queue.Empty:
        proc.kill()
        raise AssertionError(f"emulate printed too little in 60 s (exit {proc.wait()}): {proc.stderr.read()}") from None


def interrupt(proc) -> int:
    """Ctrl-C; the exit status (the emulator stops cleanly, no traceback)."""
    proc.send_signal(signal.SIGINT)
    try:
        code = proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
    err = proc.stderr.read()
    assert "Traceback" not in err, err
    return code


@pytest.mark.parametrize("model, protocol", [("e-puck1", "binary"), ("e-puck2", "ascii")])
def test_probe_reaches_an_emulated_robot_in_another_process(model, protocol, capsys):
    proc, lines = start_emulate("--model", model, "--protocol", protocol)
    try:
        port = re.fullmatch(rf"emulated {model} on (\S+)", lines[0])[1]
        assert lines[1] == f"connect: python -m firmware_bridge probe --port {port} --model {model} --protocol {protocol}"
        capsys.readouterr()
        assert main(["probe", "--port", port, "--model", model, "--protocol", protocol, "--json"]) == 0
        result = json.loads(capsys.readouterr().out)
        assert result["motor_test"]["ok"] and result["firmware"].startswith("Version")
    finally:
        code = interrupt(proc)
    assert code == 0


def test_a_can_robot_in_another_process_over_the_serial_interface():
    from controller import backends

    proc, lines = start_emulate("--model", "e-puck2", "--can", "--node-id", "43")
    try:
        channel = re.fullmatch(r"emulated e-puck2 Aseba node 43 on python-can serial channel (\S+)", lines[0])[1]
        with backends.create("epuck2-can", interface="serial", channel=channel, node_ids=[43],
                             bus_options={"timeout": 0.005}, watchdog_s=None) as robot:
            raw = robot.read_proximity()
            assert raw.shape == (1, 8) and 0 < raw.min() and raw.max() < 300       # alone in an open arena
            robot.set_wheel_speeds([[300, -300]])                                    # read back: the node holds it
            start = time.monotonic()
            for _ in range(10):
                robot.read_proximity()
            per_read = (time.monotonic() - start) / 10
            print(f"a proximity read across processes: {per_read * 1000:.0f} ms")
            assert per_read < 0.1                                                  # a control tick is 0.1 s
            assert np.array_equal(robot.read_proximity().shape, (1, 8))
    finally:
        code = interrupt(proc)
    assert code == 0


@pytest.mark.parametrize("flags, message", [
    (["--can"], "--can: only e-puck2s have their Aseba VM on CAN"),
    (["--model", "e-puck2", "--can", "--stuck-wheels"], "--stuck-wheels: a fault of the serial emulator"),
    (["--model", "e-puck2", "--can", "--node-id", "300"], "--node-id: Aseba CAN node ids are 0..255"),
    (["--node-id", "43"], "--firmware and --node-id are options of the CAN emulator"),
    (["--garble", "1.5"], "--garble: must be a probability in 0..1, got 1.5"),
])
def test_bad_emulate_flags_are_one_line_errors(flags, message, capsys):
    with pytest.raises(SystemExit) as err:
        main(["emulate", *flags])
    assert err.value.code == 2 and message in capsys.readouterr().err
