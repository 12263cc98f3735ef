"""Opening a configured lab: a HardwareBackend over the lab's robots (emulated ones started here)."""
from __future__ import annotations

from sim_backend.ir import REFLECTANCE

from .backend import HardwareBackend
from .config import ConfigError, LabConfig, load_lab, require_start_poses
from .perception import TrackedProximity, partner_gain, subscribe_tracked


def open_lab(lab: LabConfig | str, timeout: float = 1.0, clock_scale: float = 1.0,
             **backend_options) -> HardwareBackend:
    """All robots must be serial and of one model; each robot's ir_baseline, perception source and
    partner-calibration gain are applied (robots with perception 'tracker' need ``backend.tracked``).

    Robots whose port is "emulated" are firmware emulators sharing one simulated world (the
    lab's arena and start poses) on a clock running ``clock_scale`` times real time; the
    backend's ``emulated_world`` is that world (for a simulated overhead camera); each emulated
    robot reflects the others' IR as its ``[perception] shell`` says (sim_backend.ir.REFLECTANCE).
    """
    lab = load_runnable_lab(lab)
    model = lab.robots[0].model
    emulators, ports, world = [], [], None
    if any(robot.port == "emulated" for robot in lab.robots):
        from .emulated_world import EmulatedWorld
        world = EmulatedWorld(len(lab.robots), lab_arena_size(lab), lab_start_poses(lab) or None,
                              clock_scale=clock_scale, reflectance=[REFLECTANCE[r.shell] for r in lab.robots])
    for i, robot in enumerate(lab.robots):
        if robot.port == "emulated":
            from .emulator import Epuck1Emulator
            emulators.append(Epuck1Emulator(seed=i, model=model, world=world, robot=i))
            ports.append(emulators[-1].port)
        else:
            ports.append(robot.port)

    def stop_emulators():
        for e in emulators:
            e.stop()
    try:
        backend = HardwareBackend(ports, ids=[r.id for r in lab.robots], timeout=timeout, on_close=stop_emulators,
                                  model=model, ir_baseline=[r.ir_baseline for r in lab.robots],
                                  perception=[r.perception for r in lab.robots],
                                  ir_gain=[partner_gain(r.ir_partner_threshold) for r in lab.robots],
                                  clock_scale=clock_scale if world is not None else 1.0, **backend_options)
        backend.emulated_world = world
        return backend
    except Exception:
        stop_emulators()
        raise


def load_runnable_lab(lab: LabConfig | str, episodes: bool = False) -> LabConfig:
    """The lab config, checked also for what opening it needs (serial robots of one model) and, with
    ``episodes``, what running experiments needs (a start pose per robot); ConfigError if not."""
    lab = load_lab(lab) if not isinstance(lab, LabConfig) else lab
    if episodes:
        require_start_poses(lab)
    for robot in lab.robots:
        if robot.transport != "serial":
            raise ConfigError(f"{robot.path}: transport.kind: only serial robots open as a HardwareBackend")
    models = {robot.model for robot in lab.robots}
    if len(models) > 1:
        raise ConfigError(f"{lab.path}: robots: one HardwareBackend drives one model, got {sorted(models)}")
    return lab


def watch_tracked_poses(session, backend: HardwareBackend, lab: LabConfig) -> list:
    """For robots with perception 'tracker': their proximity from the tracker's pose topics (the
    subscriptions are returned; they end with the session)."""
    if "tracker" not in backend.perception:
        return []
    from controller.bus.topics import robot_prefix

    world = backend.emulated_world
    backend.tracked = TrackedProximity(len(lab.robots), lab_arena_size(lab), None if world is None else world.now)
    return subscribe_tracked(session, backend.tracked, [robot_prefix(r.id, lab.name) for r in lab.robots])


def lab_arena_size(lab: LabConfig) -> tuple:
    return tuple(lab.arena_size_m)


def lab_start_poses(lab: LabConfig) -> list:
    return [tuple(p) for p in lab.start_poses]
