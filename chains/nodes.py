"""The bus nodes as processes: `python -m chains node world|robots|tracker|controller|observer ...`.

Each ``*_main`` opens its own Zenoh session, serves until SIGTERM/SIGINT, a ``stop`` control
command, or (with ``parent``) the death of the process that started it, then closes cleanly.
The experiment's ``--bus`` path starts these same functions as spawned processes
(chains.bus_stack); a lab starts them by hand on its PCs (docs/lab.md).
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import threading


def _session(connect, listen=(), mode="client", zenoh_config=None):
    """A client session to ``connect``; or, with ``zenoh_config``, the session a Zenoh config file
    describes (a secured lab: TLS, user/password; docs/bus-security.md)."""
    import zenoh

    from controller.bus import session_config
    if zenoh_config:
        from controller.bus_security import load_config
        return zenoh.open(load_config(zenoh_config))
    return zenoh.open(session_config(mode=mode, connect=list(connect), listen=list(listen)))


def _stopper(parent: int | None):
    stop = threading.Event()

    def on_signal(*_):
        stop.set()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, on_signal)
    return lambda: stop.is_set() or (parent is not None and os.getppid() != parent)


def world_main(connect, name: str, seeds, pair_config: dict | None = None, parent: int | None = None,
               stream_period_s: float | None = None, step_timeout: float = 10.0, zenoh_config=None) -> None:
    """A simulated world of one arena per seed (chains.pair.make_world), served as robot node ``name``."""
    import time

    from controller.remote import RobotNode

    from .pair import PairConfig, make_world

    def rebuild(cfg: dict):
        return make_world(cfg["seeds"], PairConfig(arena_size=tuple(cfg.get("arena_size", (2.0, 2.0)))),
                          int(cfg.get("robots_per_arena", 2)))

    should_stop = _stopper(parent)
    with _session(connect, zenoh_config=zenoh_config) as session:
        node = RobotNode(session, rebuild({"seeds": seeds, **(pair_config or {})}), name, rebuild=rebuild,
                         stream_period_s=stream_period_s, step_timeout=step_timeout)
        try:
            from controller.topics import alive_key
            token = session.liveliness().declare_token(alive_key("world", name))
            while not should_stop():
                time.sleep(0.05)
            token.undeclare()
        finally:
            node.close()
            node.backend.close()


def lab_main(connect, lab_path: str, clock_scale: float = 1.0, camera_seed: int = 0, parent: int | None = None,
             zenoh_config=None) -> None:
    """A lab's robots (hw_configs/<lab>/lab.toml) as robot node ``lab``, publishing IR every 0.1 s of
    the lab clock. With emulated robots (a dry run) the same process runs the simulated overhead
    camera over their shared world, publishing detection frames for the tracker node."""
    import time

    from controller.bus import publisher
    from controller.remote import RobotNode
    from controller.topics import alive_key
    from firmware_bridge.config import load_lab
    from firmware_bridge.detections import encode_frame
    from firmware_bridge.lab import open_lab, watch_tracked_poses
    from firmware_bridge.tracker_node import detections_key

    lab = load_lab(lab_path)
    should_stop = _stopper(parent)
    with _session(connect, zenoh_config=zenoh_config) as session:
        backend = open_lab(lab, clock_scale=clock_scale)
        watch_tracked_poses(session, backend, lab)
        node = RobotNode(session, backend, "lab", arena=lab.name, stream_period_s=0.1 / clock_scale)
        token = session.liveliness().declare_token(alive_key("world", "lab"))
        try:
            world = backend.emulated_world
            if world is None:
                while not should_stop():
                    time.sleep(0.05)
                return
            from sim_backend.overhead_camera import OverheadCamera
            camera = OverheadCamera([r.marker_id for r in lab.robots], seed=camera_seed)
            frames = publisher(session, detections_key(lab.name))
            period = 1.0 / (camera.params.frame_rate * clock_scale)
            while not should_stop():
                t, poses = world.poses()
                for frame in camera.step(t, poses):
                    frames.put(encode_frame(frame.seq, frame.t, frame.detections))
                time.sleep(period)
        finally:
            if backend.tracked is not None:      # perception 'tracker': how old the poses behind its IR were
                print(f"lab {lab.name}: tracker perception pose age (lab s): {backend.tracked.latency_summary()}",
                      file=sys.stderr, flush=True)
            token.undeclare()
            node.close()
            node.backend.close()


def tracker_main(connect, lab_path: str, parent: int | None = None, zenoh_config=None) -> None:
    """The tracker node for a lab's markers (firmware_bridge.tracker_node)."""
    from controller.topics import alive_key
    from firmware_bridge.config import load_lab
    from firmware_bridge.tracker_node import TrackerNode

    lab = load_lab(lab_path)
    should_stop = _stopper(parent)
    with _session(connect, zenoh_config=zenoh_config) as session:
        node = TrackerNode(session, lab.name, {r.marker_id: r.id for r in lab.robots})
        token = session.liveliness().declare_token(alive_key("tracker", lab.name))
        try:
            while not should_stop():
                node.process(timeout=0.02)
        finally:
            token.undeclare()
            node.close()


def controller_main(connect, robot_id: str, arena: str | None = None, lockstep: bool = True,
                    stale_s: float = 1.0, parent: int | None = None, zenoh_config=None, hold: bool = False) -> None:
    """``hold``: start without driving the robot until the experiment configures and releases it (a lab)."""
    from controller.controller_node import ControllerNode

    should_stop = _stopper(parent)
    with _session(connect, zenoh_config=zenoh_config) as session:
        node = ControllerNode(session, robot_id, arena=arena, lockstep=lockstep, stale_s=stale_s, hold=hold)
        try:
            node.run(should_stop)
        finally:
            node.close()


def observer_main(connect, name: str = "observer", parent: int | None = None, zenoh_config=None) -> None:
    from .observer_node import ObserverNode

    should_stop = _stopper(parent)
    with _session(connect, zenoh_config=zenoh_config) as session:
        node = ObserverNode(session, name)
        try:
            node.run(should_stop)
        finally:
            node.close()


def main(argv) -> int:
    parser = argparse.ArgumentParser(prog="python -m chains node", description=__doc__)
    sub = parser.add_subparsers(dest="kind", required=True)
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--connect", action="append", default=[],
                        help="Zenoh endpoint of the lab's router, e.g. tcp/192.0.2.10:7447 (repeatable)")
    common.add_argument("--zenoh-config", metavar="FILE",
                        help="a Zenoh client config instead (TLS, user/password: hw_configs/zenoh/client.json5)")
    w = sub.add_parser("world", parents=[common], help="a simulated world of N arenas with two e-pucks each")
    w.add_argument("--name", default="world")
    w.add_argument("--seeds", default="0", help="comma-separated arena seeds, one arena per seed")
    w.add_argument("--stream", type=float, default=None, metavar="PERIOD_S",
                   help="wall-clock mode: publish IR every PERIOD_S (default: lockstep, stepped by the experiment)")
    c = sub.add_parser("controller", parents=[common], help="one agent's brain and behaviours")
    c.add_argument("--robot", required=True, help="robot id, e.g. a0/r1 (simulator) or epuck-3 with --arena")
    c.add_argument("--arena", default=None)
    c.add_argument("--wall-clock", action="store_true", help="answer each IR reading at once (real robots)")
    c.add_argument("--stale", type=float, default=1.0, help="pause after this many s without IR (wall clock)")
    c.add_argument("--hold", action="store_true", help="do not drive the robot until the experiment releases it")
    o = sub.add_parser("observer", parents=[common], help="the reward observer (poses in, DA out)")
    o.add_argument("--name", default="observer")
    r = sub.add_parser("robots", parents=[common], help="a lab's robots through the firmware bridge (wall clock)")
    r.add_argument("--lab", required=True, help="hw_configs/<lab>/lab.toml")
    r.add_argument("--clock-scale", type=float, default=1.0, help="emulated robots only: K times real time")
    t = sub.add_parser("tracker", parents=[common], help="the overhead tracker for a lab's markers")
    t.add_argument("--lab", required=True, help="hw_configs/<lab>/lab.toml")
    args = parser.parse_args(argv)
    if not args.connect and not args.zenoh_config:
        parser.error("give the router's endpoint with --connect, or a Zenoh config with --zenoh-config")
    import zenoh

    from controller.bus_security import SecurityConfigError
    from firmware_bridge.config import ConfigError
    try:
        _run_node(args)
    except (ConfigError, SecurityConfigError) as exc:           # a bad lab file or Zenoh config: one line
        raise SystemExit(f"error: {exc}") from None
    except zenoh.ZError as exc:
        why = str(exc).split(" at /", 1)[0]                      # zenoh appends its own source path
        raise SystemExit(f"error: {args.zenoh_config or ', '.join(args.connect)}: {why}") from None
    print(json.dumps({"node": args.kind, "stopped": True}))
    return 0


def _run_node(args) -> None:
    secured = {"zenoh_config": args.zenoh_config}
    if args.kind in ("robots", "tracker"):
        from firmware_bridge.lab import load_runnable_lab
        load_runnable_lab(args.lab)                              # before any session is opened
    if args.kind == "world":
        world_main(args.connect, args.name, [int(s) for s in args.seeds.split(",")],
                   stream_period_s=args.stream, **secured)
    elif args.kind == "controller":
        controller_main(args.connect, args.robot, args.arena, lockstep=not args.wall_clock, stale_s=args.stale,
                        hold=args.hold, **secured)
    elif args.kind == "robots":
        lab_main(args.connect, args.lab, args.clock_scale, **secured)
    elif args.kind == "tracker":
        tracker_main(args.connect, args.lab, **secured)
    else:
        observer_main(args.connect, args.name, **secured)
