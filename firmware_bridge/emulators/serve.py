"""`python -m firmware_bridge emulate`: one emulated robot that another process connects to, until Ctrl-C.

Serial (e-puck1 or e-puck2): the firmware emulator on a pseudo-terminal; connect to the printed port as
to /dev/rfcommN (``probe --port``, a robot file's ``transport.port``). It answers ASCII and binary
commands alike, as the firmware does; ``--protocol`` only picks the probe command printed.

CAN (e-puck2, ``--can``): python-can's ``virtual`` bus lives inside one process, ``udp_multicast``
sends to a multicast group (not loopback-only), and ``socketcan``'s ``vcan`` needs root and a kernel
module. What another process can reach without any of them is python-can's ``serial`` interface (CAN
frames over a serial line): the emulated Aseba node talks on one pseudo-terminal, the client on a
second one, and a null-modem thread copies the bytes between the two masters. Connect with
``interface="serial"`` and the printed channel.
"""
from __future__ import annotations

import os
import select
import signal
import threading
import time
import tty

SERIAL_READ_S = 0.005      # python-can's serial interface blocks this long on an empty read (its `timeout`)


class NullModem:
    """Two pseudo-terminals whose masters are joined: bytes written to one slave come out of the other."""

    def __init__(self):
        self._fds = []
        for _ in range(2):
            master, slave = os.openpty()
            tty.setraw(slave)
            self._fds.append((master, slave))
        self.ends = tuple(os.ttyname(slave) for _, slave in self._fds)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._relay, name="null-modem", daemon=True)
        self._thread.start()

    def _relay(self) -> None:
        (a, _), (b, _) = self._fds
        other = {a: b, b: a}
        while not self._stop.is_set():
            ready, _, _ = select.select([a, b], [], [], 0.05)
            for fd in ready:
                try:
                    data = os.read(fd, 4096)
                except OSError:         # no slave open on that side yet
                    continue
                os.write(other[fd], data)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1)
        for master, slave in self._fds:
            os.close(master)
            os.close(slave)


def serial_robot(model: str, protocol: str, seed: int, faults: dict):
    """(the emulator, the lines to print)."""
    from .emulator import Epuck1Emulator

    emu = Epuck1Emulator(seed=seed, model=model, **faults)
    return emu, [f"emulated {model} on {emu.port}",
                 f"connect: python -m firmware_bridge probe --port {emu.port} --model {model} --protocol {protocol}"]


def can_robot(node_id: int, seed: int, faults: dict):
    """(the emulator and its null modem, the lines to print)."""
    from .can_emulator import CanEpuck2Emulator

    modem = NullModem()
    robot_end, host_end = modem.ends
    try:
        emu = CanEpuck2Emulator(robot_end, node_id=node_id, seed=seed, interface="serial",
                                bus_options={"timeout": SERIAL_READ_S}, **faults)
    except Exception:
        modem.close()
        raise
    return (emu, modem), [
        f"emulated e-puck2 Aseba node {node_id} on python-can serial channel {host_end}",
        f"connect: controller.backends.create(\"epuck2-can\", interface=\"serial\", channel=\"{host_end}\", "
        f"node_ids=[{node_id}], bus_options={{\"timeout\": {SERIAL_READ_S}}})"]


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def run_until_interrupted(parts, lines, print_line=print) -> None:
    """Print where to connect, then wait for Ctrl-C (or SIGTERM) and stop the emulator."""
    signal.signal(signal.SIGTERM, _interrupt)
    signal.signal(signal.SIGINT, signal.default_int_handler)    # even if started with SIGINT ignored (a & job)
    for line in lines:
        print_line(line)
    try:
        while True:
            time.sleep(0.2)
    except KeyboardInterrupt:
        pass
    finally:
        for part in parts:
            (part.stop if hasattr(part, "stop") else part.close)()
