"""Opening a configured lab: the backend the lab file names (controller.backends), over the lab's
robots (emulated ones started here)."""
from __future__ import annotations

from controller import backends

from .config import EMULATED, LAB_BACKENDS, ConfigError, LabConfig, load_lab, require_start_poses
from .perception import TrackedProximity, partner_gain, subscribe_tracked
from .robot_backend import RobotBackend


def _serial_link(lab: LabConfig) -> dict:
    return {"ports": [r.port for r in lab.robots]}


def _can_link(lab: LabConfig) -> dict:
    first = lab.robots[0]                          # one bus per lab (load_runnable_lab)
    return {"node_ids": [r.node_id for r in lab.robots], "interface": first.interface, "channel": first.port}


LINK = {"serial": _serial_link, "can": _can_link}       # the backend's link arguments, by transport.kind


def open_lab(lab: LabConfig | str, timeout: float | None = None, clock_scale: float = 1.0,
             **backend_options) -> RobotBackend:
    """``backends.create(lab.backend, ...)`` over the lab's robots: their ids, links, ir_baseline,
    perception source and partner-calibration gain (robots with perception 'tracker' need
    ``backend.tracked``). ``timeout``: per reply, the backend's default if None.

    Robots whose port is "emulated" are firmware emulators sharing one simulated world (the
    lab's arena and start poses) on a clock running ``clock_scale`` times real time; the
    backend's ``emulated_world`` is that world (for a simulated overhead camera); each emulated
    robot reflects the others' IR as its ``[perception] shell`` says (sim_backend.ir.REFLECTANCE).
    """
    lab = load_runnable_lab(lab)
    transport = LAB_BACKENDS[lab.backend][1]
    link, emulated = LINK[transport](lab), None
    if any(robot.port == EMULATED for robot in lab.robots):
        from .emulators import lab_robots
        emulated = lab_robots.start(lab, transport, link, clock_scale)
        link = emulated.link
    options = {"timeout": timeout} if timeout is not None else {}
    try:
        backend = backends.create(
            lab.backend, **link, ids=[r.id for r in lab.robots], ir_baseline=[r.ir_baseline for r in lab.robots],
            perception=[r.perception for r in lab.robots],
            ir_gain=[partner_gain(r.ir_partner_threshold) for r in lab.robots],
            clock_scale=clock_scale if emulated is not None else 1.0,
            on_close=emulated.stop if emulated is not None else None, **options, **backend_options)
    except Exception:
        if emulated is not None:
            emulated.stop()
        raise
    backend.emulated_world = emulated.world if emulated is not None else None
    return backend


def load_runnable_lab(lab: LabConfig | str, episodes: bool = False) -> LabConfig:
    """The lab config, checked also for what opening it needs (every robot of the model and transport
    its backend drives; a CAN lab on one bus) and, with ``episodes``, what running experiments needs
    (a start pose per robot); ConfigError if not."""
    lab = load_lab(lab) if not isinstance(lab, LabConfig) else lab
    if episodes:
        require_start_poses(lab)
    model, transport = LAB_BACKENDS[lab.backend]
    for robot in lab.robots:
        for key, value, wanted in (("transport.kind", robot.transport, transport), ("robot.model", robot.model, model)):
            if value != wanted:
                raise ConfigError(f"{robot.path}: {key}: is {value!r}, but the lab's backend {lab.backend!r} drives "
                                  f"{model} robots over {transport} (lab.toml backend, or the first robot's)")
        if robot.perception == "tof" and lab.backend != "epuck2":
            raise ConfigError(f"{robot.path}: perception.source: 'tof' needs e-puck2s on serial (backend epuck2), "
                              f"this lab's backend is {lab.backend!r}")
    if transport == "can":
        first = lab.robots[0]
        for robot in lab.robots[1:]:
            if (robot.port, robot.interface) != (first.port, first.interface):
                raise ConfigError(f"{robot.path}: transport.port: a CAN lab's robots share one bus: "
                                  f"{robot.interface}:{robot.port} differs from {first.path.name}'s "
                                  f"{first.interface}:{first.port} (all 'emulated', or all the same channel)")
    return lab


def watch_tracked_poses(session, backend: RobotBackend, lab: LabConfig) -> list:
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
