"""Opening a configured lab: a HardwareBackend over the lab's robots (emulated ones started here)."""
from __future__ import annotations

from .backend import HardwareBackend
from .config import ConfigError, LabConfig, load_lab


def open_lab(lab: LabConfig | str, timeout: float = 1.0) -> HardwareBackend:
    lab = load_lab(lab) if not isinstance(lab, LabConfig) else lab
    emulators, ports = [], []
    for i, robot in enumerate(lab.robots):
        if robot.transport != "serial" or robot.model != "e-puck1":
            raise ConfigError(f"{robot.path}: transport.kind: only serial e-puck1 robots are supported so far")
        if robot.port == "emulated":
            from .emulator import Epuck1Emulator
            emulators.append(Epuck1Emulator(seed=i))
            ports.append(emulators[-1].port)
        else:
            ports.append(robot.port)

    def stop_emulators():
        for e in emulators:
            e.stop()
    try:
        return HardwareBackend(ports, ids=[r.id for r in lab.robots], timeout=timeout, on_close=stop_emulators)
    except Exception:
        stop_emulators()
        raise
