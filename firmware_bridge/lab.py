"""Opening a configured lab: a HardwareBackend over the lab's robots (emulated ones started here)."""
from __future__ import annotations

from .backend import HardwareBackend
from .config import ConfigError, LabConfig, load_lab


def open_lab(lab: LabConfig | str, timeout: float = 1.0, **backend_options) -> HardwareBackend:
    """All robots must be serial and of one model; each robot's ir_baseline is applied."""
    lab = load_lab(lab) if not isinstance(lab, LabConfig) else lab
    models = {robot.model for robot in lab.robots}
    for robot in lab.robots:
        if robot.transport != "serial":
            raise ConfigError(f"{robot.path}: transport.kind: only serial robots open as a HardwareBackend")
    if len(models) > 1:
        raise ConfigError(f"{lab.path}: robots: one HardwareBackend drives one model, got {sorted(models)}")
    model = models.pop()
    emulators, ports = [], []
    for i, robot in enumerate(lab.robots):
        if robot.port == "emulated":
            from .emulator import Epuck1Emulator
            emulators.append(Epuck1Emulator(seed=i, model=model))
            ports.append(emulators[-1].port)
        else:
            ports.append(robot.port)

    def stop_emulators():
        for e in emulators:
            e.stop()
    try:
        return HardwareBackend(ports, ids=[r.id for r in lab.robots], timeout=timeout, on_close=stop_emulators,
                               model=model, ir_baseline=[r.ir_baseline for r in lab.robots], **backend_options)
    except Exception:
        stop_emulators()
        raise
