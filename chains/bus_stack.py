"""`--bus`: every component as a separate process, talking over Zenoh on loopback.

The experiment process opens the hub session (a peer listening on a free loopback port,
multicast scouting off); the world node, the observer node and one controller node per robot
are spawned processes (spawn start method: never fork after zenoh.open) connecting to it as
clients, which the hub routes for. They are all stopped at the end, also on Ctrl-C or failure:
SIGTERM first, then SIGKILL for anything still alive; a node also exits when its parent dies.

Over a secured router (``clients``: a folder of one Zenoh client config per user, written by
``python -m controller.bus.security lab-files``; docs/bus-security.md) there is no hub: the
experiment and every node are clients of that router, each logged in as its own user.
"""
from __future__ import annotations

import dataclasses
import json
import multiprocessing
import os
import socket
import time
from pathlib import Path

from controller.bus import messages as m
from controller import state_io
from controller.bus.session import BrainServiceError, get_brain, request, request_json, set_brain
from controller.bus.remote import STEP, BusBackend, BusError, node_key, split_records
from controller.bus.topics import alive_key, topic

from . import nodes as nodes_module
from .observer_node import control_key


STARTUP_S_PER_NODE = 5.0     # the start of a stack waits this much longer for each controller node


def free_endpoint() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def user_of(alive: str) -> str:
    """The bus user of the node holding liveliness token ``alive``: a robot node's user is its node name
    (``epuck/alive/world/<name>``), any other node's its role (observer, tracker, controller)."""
    role, name = alive.split("/")[2:4]
    return name if role == "world" else role


def secured_clients(folder, users) -> Path:
    """The folder of client configs, checked to hold one for the experiment, the controllers and ``users``."""
    folder = Path(folder)
    missing = [f"{u}.json5" for u in ("experiment", "controller", *users) if not (folder / f"{u}.json5").is_file()]
    if missing:
        raise ValueError(f"{folder}: no client config {', '.join(missing)} (write them with "
                         "python -m controller.bus.security lab-files; docs/bus-security.md)")
    return folder


def client_file_config(folder: Path, user: str):
    from controller.bus.security import load_config
    return load_config(folder / f"{user}.json5")


class BusStack:
    """The processes of a bus run and the experiment's handle on them.

    ``nodes``: (label, target, args, kwargs, liveliness key) of the nodes started first (a robot
    node named ``robot_node``, the observer, ...); then one controller node per robot the robot
    node serves, with ``controller_options``. ``BusStack.simulated`` and ``BusStack.lab`` (a
    dry run on emulated e-pucks, chains.lab_pairs) build the two stacks the experiments use.
    """

    def __init__(self, nodes, robot_node: str = "world", controller_options: dict | None = None,
                 timeout: float = 30.0, clients=None):
        import zenoh

        from controller.bus.session import session_config

        self.timeout, self.robot_node = timeout, robot_node
        self.clients = secured_clients(clients, [user_of(spec[4]) for spec in nodes]) if clients else None
        if self.clients:
            self.endpoint = None
            self.session = zenoh.open(client_file_config(self.clients, "experiment"))
        else:
            self.endpoint = free_endpoint()
            self.session = zenoh.open(session_config(mode="peer", listen=[self.endpoint]))
        self._ctx = multiprocessing.get_context("spawn")
        self.processes: dict[str, multiprocessing.Process] = {}
        self._specs: dict = {}
        self.outgoing: list = []          # (label, robot prefix, archive bytes) of every replaced agent
        self.prefixes: list = []
        self._alive: set = set()
        self._start_keys = [spec[4] for spec in nodes]
        self._alive_sub = self.session.liveliness().declare_subscriber(
            "epuck/alive/**", self._on_alive, history=True)
        self._token = self.session.liveliness().declare_token(alive_key("experiment", "experiment"))
        try:
            for label, target, args, kwargs, key in nodes:
                self._spawn(label, target, user_of(key), *args, **kwargs)
            self._wait_alive(self._start_keys)
            self.world = BusBackend(self.session, robot_node, timeout=timeout)
            self.prefixes = json.loads(request(self.session, node_key(robot_node, "robots"), None, timeout,
                                               BusError))["prefixes"]
            for prefix in self.prefixes:
                robot = prefix[len("epuck/"):]
                self._spawn(f"controller {robot}", nodes_module.controller_main, "controller", robot,
                            **(controller_options or {}))
            # every controller is a process importing the brain: on a loaded machine many take a while
            self._wait_alive(self._expected(), self.timeout + STARTUP_S_PER_NODE * len(self.prefixes))
        except BaseException:
            self.close()
            raise

    @classmethod
    def simulated(cls, n_arenas: int, arena_size=(2.0, 2.0), timeout: float = 30.0, step_timeout: float = 10.0,
                  clients=None, robots_per_arena: int = 2):
        """A lockstep simulated world of ``n_arenas`` arenas (pairs, or ``robots_per_arena`` robots each), the
        observer and the controllers."""
        return cls([("world", nodes_module.world_main, ("world", list(range(n_arenas)),
                                                        {"arena_size": list(arena_size),
                                                         "robots_per_arena": int(robots_per_arena)}),
                     {"step_timeout": step_timeout}, alive_key("world", "world")),
                    ("observer", nodes_module.observer_main, ("observer",), {}, alive_key("observer", "observer"))],
                   timeout=timeout, clients=clients)

    def _on_alive(self, sample) -> None:
        import zenoh

        key = str(sample.key_expr)
        (self._alive.add if sample.kind == zenoh.SampleKind.PUT else self._alive.discard)(key)

    def _spawn(self, label: str, target, user: str, *args, **kwargs) -> None:
        """Start node ``label``: a client of the hub, or (secured) of the router, logged in as ``user``."""
        if self.clients:
            args, kwargs = ([], *args), {**kwargs, "zenoh_config": str(self.clients / f"{user}.json5")}
        else:
            args = ([self.endpoint], *args)
        self._launch(label, target, args, kwargs)

    def _launch(self, label: str, target, args, kwargs) -> None:
        self._specs[label] = (target, args, kwargs)
        process = self._ctx.Process(target=target, args=args, kwargs={"parent": os.getpid(), **kwargs},
                                    name=label, daemon=True)
        process.start()
        self.processes[label] = process

    def _wait_alive(self, keys, timeout: float | None = None) -> None:
        timeout = self.timeout if timeout is None else timeout
        deadline = time.monotonic() + timeout
        while True:
            missing = [k for k in keys if k not in self._alive]
            if not missing:
                return
            dead = [label for label, p in self.processes.items() if not p.is_alive()]
            if dead:
                raise RuntimeError(f"bus node(s) {', '.join(dead)} exited while starting")
            if time.monotonic() > deadline:
                raise RuntimeError(f"bus node(s) not up within {timeout:g} s: {', '.join(missing)}")
            time.sleep(0.02)

    # ---- the experiment's calls ------------------------------------------------
    def rig(self, log=print):
        """The rig that runs pairs on this stack's robots (chains.rig)."""
        from .bus_pairs import BusRig
        return BusRig(self, log)

    def node_fault(self, grace: float = 3.0) -> bool:
        """After a failed call: is a node gone (its token vanished or its process died)? A vanished
        node's token can take a moment to disappear, hence the grace period."""
        deadline = time.monotonic() + grace
        while True:
            if self.missing_nodes() or any(not p.is_alive() for p in self.processes.values()):
                return True
            if time.monotonic() > deadline:
                return False
            time.sleep(0.02)

    def missing_nodes(self) -> list:
        """Liveliness tokens of this run's nodes that are not there (a node crashed or lost its link)."""
        return [k for k in self._expected() if k not in self._alive]

    def wait_for_nodes(self, timeout: float | None = None) -> list[str]:
        """After a fault: restart the nodes this stack started that have died, wait until every node
        is alive again (or raise after ``timeout``); the labels of the restarted nodes."""
        restarted = []
        for label, process in list(self.processes.items()):
            if not process.is_alive():
                process.join(timeout=1)
                self._launch(label, *self._specs[label])
                restarted.append(label)
        saved, self.timeout = self.timeout, timeout or self.timeout
        try:
            self._wait_alive([k for k in self._expected()])
        finally:
            self.timeout = saved
        return restarted

    def _expected(self) -> list:
        return self._start_keys + [alive_key("controller", p[len("epuck/"):]) for p in self.prefixes]

    def configure_world(self, seeds, arena_size, robots_per_arena: int = 2) -> None:
        request_json(self.session, node_key(self.robot_node, "configure"),
                     {"seeds": [int(s) for s in seeds], "arena_size": list(arena_size),
                      "robots_per_arena": int(robots_per_arena)}, self.timeout, BusError)

    def control(self, prefix: str, cmd: dict) -> dict:
        return request_json(self.session, topic(prefix, "control"), cmd, self.timeout, BusError)

    def observer(self, cmd: dict) -> dict:
        return request_json(self.session, control_key("observer"), cmd, self.timeout, BusError)

    def reset_world(self, places, stop: bool = True) -> None:
        """Robots placed (index, pose); with ``stop`` every robot's wheels stopped."""
        request_json(self.session, node_key(self.robot_node, "reset"),
                     {"place": [[i, *pose] for i, pose in places], "stop": bool(stop)}, self.timeout, BusError)

    def step(self, k: int, dt: float):
        """One lockstep tick of the whole stack; the poses after it (sequence k + 1)."""
        data = request(self.session, node_key(self.robot_node, "step"), STEP.pack(k, dt), self.timeout, BusError,
                       retry=False)
        return split_records(data, m.POSE)

    def configure_agent(self, prefix: str, kind: str, seed: int, config, params, **extra) -> None:
        """A new agent on a robot's controller: kind, seed, learning, brain and action parameters."""
        self.control(prefix, {"op": "configure", "kind": kind, "seed": int(seed), "learning": config.learning,
                              "brain": params.to_dict(), "action": dataclasses.asdict(config.action), **extra})

    def archive_outgoing(self, prefixes, label: str) -> None:
        """Read back the agents that have lived on these robots (not experts, not untouched ones) into
        ``outgoing`` before new agents replace them."""
        for prefix in prefixes:
            try:
                data = self.get_brain(prefix)
            except BrainServiceError:            # a rule-based expert: no neural state
                continue
            if state_io.from_bytes(data, "brain get")[0].ticks[0] > 0:
                self.outgoing.append((label, prefix, data))

    def get_brain(self, prefix: str) -> bytes:
        return get_brain(self.session, topic(prefix, "brain"), self.timeout)

    def set_brain(self, prefix: str, data: bytes) -> dict:
        return set_brain(self.session, topic(prefix, "brain"), data, self.timeout)

    def close(self) -> None:
        for label, process in self.processes.items():
            if process.is_alive():
                process.terminate()
        deadline = time.monotonic() + 10
        for process in self.processes.values():
            process.join(timeout=max(0.1, deadline - time.monotonic()))
            if process.is_alive():
                process.kill()
                process.join(timeout=5)
        try:
            self._token.undeclare()
            self._alive_sub.undeclare()
        finally:
            self.session.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()

