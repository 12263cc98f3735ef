"""The emulated robots of a lab (robots whose transport.port is "emulated"): one shared simulated world
(the lab's arena and start poses, on a clock ``clock_scale`` times real time) and a firmware emulator
per robot, on a pseudo-terminal (serial) or on one python-can virtual bus (CAN)."""
from __future__ import annotations

from dataclasses import dataclass, field

from sim_backend.ir import REFLECTANCE

from ..config import EMULATED, LabConfig
from .can_emulator import CanEpuck2Emulator, unique_channel
from .emulated_world import EmulatedWorld
from .emulator import Epuck1Emulator


@dataclass
class EmulatedRobots:
    world: EmulatedWorld
    link: dict                        # the backend's link arguments that reach the emulators
    emulators: list = field(default_factory=list)

    def stop(self) -> None:
        for e in self.emulators:
            e.stop()


def _serial(lab: LabConfig, world: EmulatedWorld, link: dict, robots: EmulatedRobots) -> EmulatedRobots:
    robots.link = {"ports": list(link["ports"])}
    for i, robot in enumerate(lab.robots):
        if robot.port == EMULATED:
            robots.emulators.append(Epuck1Emulator(seed=i, model=robot.model, world=world, robot=i))
            robots.link["ports"][i] = robots.emulators[-1].port
    return robots


def _can(lab: LabConfig, world: EmulatedWorld, link: dict, robots: EmulatedRobots) -> EmulatedRobots:
    channel = unique_channel(lab.name)              # all of the lab's robots are emulated (load_runnable_lab)
    robots.link = {**link, "interface": "virtual", "channel": channel, "ignore_config": True}
    for i, robot in enumerate(lab.robots):
        robots.emulators.append(CanEpuck2Emulator(channel, node_id=robot.node_id, seed=i, world=world, robot=i))
    return robots


BY_TRANSPORT = {"serial": _serial, "can": _can}


def start(lab: LabConfig, transport: str, link: dict, clock_scale: float = 1.0) -> EmulatedRobots:
    """Start the emulated robots of ``lab``; ``link`` is what the backend would get for real robots."""
    world = EmulatedWorld(len(lab.robots), tuple(lab.arena_size_m), [tuple(p) for p in lab.start_poses] or None,
                          clock_scale=clock_scale, reflectance=[REFLECTANCE[r.shell] for r in lab.robots])
    started = EmulatedRobots(world, {})
    try:
        return BY_TRANSPORT[transport](lab, world, link, started)
    except Exception:
        started.stop()                  # the emulators already running
        raise
