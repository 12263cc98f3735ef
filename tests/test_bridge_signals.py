"""A controller process killed with SIGTERM/SIGINT leaves its robot stopped (the emulator runs in its own process)."""
import multiprocessing
import signal
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CLIENT = """
import sys, time
from firmware_bridge.backend import HardwareBackend
from firmware_bridge.safety import stop_on_signals
b = HardwareBackend([sys.argv[1]], watchdog_s=None)
with stop_on_signals(b):
    b.set_wheel_speeds([[400, 400]])
    b.read_proximity()
    print("ready", flush=True)
    time.sleep(60)
"""


def emulator_process(conn):
    from firmware_bridge.emulators.emulator import Epuck1Emulator
    emu = Epuck1Emulator(seed=1)
    conn.send(emu.port)
    while True:
        request = conn.recv()
        if request == "speeds":
            conn.send(emu.speeds.tolist())
        else:
            emu.stop()
            conn.send("bye")
            return


@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 128 + 15), (signal.SIGINT, -signal.SIGINT)])
def test_killed_controller_leaves_the_robot_stopped(sig, code):
    ctx = multiprocessing.get_context("spawn")
    here, there = ctx.Pipe()
    emulator = ctx.Process(target=emulator_process, args=(there,), daemon=True)
    emulator.start()
    client = None
    try:
        port = here.recv()
        client = subprocess.Popen([sys.executable, "-c", CLIENT, port], cwd=ROOT, stdout=subprocess.PIPE,
                                  stderr=subprocess.DEVNULL, text=True)
        assert client.stdout.readline().strip() == "ready"
        here.send("speeds")
        assert here.recv() == [400.0, 400.0]
        client.send_signal(sig)
        assert client.wait(timeout=20) == code
        here.send("speeds")
        assert here.recv() == [0.0, 0.0]
    finally:
        if client is not None and client.poll() is None:
            client.kill()
            client.wait()
        if emulator.is_alive():
            here.send("stop")
            here.recv()
        emulator.join(timeout=10)
