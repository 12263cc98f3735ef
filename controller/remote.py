"""A backend over the bus: a robot node serves any backend; BusBackend drives it through the same contract.

Node-level services (queryables), for a node named N (docs/bus.md, "Remote backend"):

    epuck/node/N/robots   -> JSON {ids, capabilities, unsupported, name}
    epuck/node/N/ir       -> the IR messages of every robot, concatenated in robot order
    epuck/node/N/wheels   <- the WHEELS messages of every robot, concatenated; reply "ok" or an error
    epuck/node/N/clock    <- empty: the time; or an f64 dt: advance by dt; reply the time as f64
    epuck/node/N/poses    -> POSE messages, concatenated (if the backend has true poses)
    epuck/node/N/place    <- u32 robot + POSE message; reply "ok" or an error

Requests are answered one at a time by the node's own thread, in arrival order, so a
wheel command is applied before a later clock advance: a simulated backend stays
deterministic over the bus.
"""
from __future__ import annotations

import json
import struct
import threading
import time
from types import MappingProxyType

import numpy as np

from . import messages as m
from .backend import PLACE, TRUE_POSES, Backend, NotSupported
from .bus import first_reply

SERVICES = ("robots", "ir", "wheels", "clock", "poses", "place")


class BusError(RuntimeError):
    """A remote robot node that did not answer, or answered with an error."""


def node_key(node: str, service: str) -> str:
    return f"epuck/node/{node}/{service}"


class RobotNode:
    """Serves ``backend`` under node name ``name`` on ``session`` from a thread of its own."""

    def __init__(self, session, backend: Backend, name: str):
        self.backend, self.name = backend, name
        self._queryables = {s: session.declare_queryable(node_key(name, s)) for s in SERVICES}
        self._seq = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, name=f"robot-node-{name}", daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        while not self._stop.is_set():
            served = False
            for service, queryable in self._queryables.items():
                query = queryable.try_recv()
                if query is not None:
                    served = True
                    with query:
                        try:
                            query.reply(str(query.key_expr), self._answer(service, query))
                        except (ValueError, NotSupported, m.MessageError, IndexError) as exc:
                            query.reply_err(f"{type(exc).__name__}: {exc}")
            if not served:
                time.sleep(0.0002)

    def _payload(self, query) -> bytes:
        return query.payload.to_bytes() if query.payload is not None else b""

    def _answer(self, service: str, query) -> bytes:
        b, t = self.backend, self.backend.time()
        self._seq += 1
        if service == "robots":
            return json.dumps({"ids": list(b.robot_ids), "name": b.name, "capabilities": sorted(b.capabilities),
                               "unsupported": dict(b.unsupported)}).encode()
        if service == "ir":
            return b"".join(m.encode(m.IR, self._seq, t, row) for row in b.read_proximity())
        if service == "poses":
            return b"".join(m.encode(m.POSE, self._seq, t, row) for row in b.poses())
        data = self._payload(query)
        if service == "wheels":
            size = m.HEADER.size + m.BODIES[m.WHEELS].size
            if len(data) != size * b.n_robots:
                raise ValueError(f"expected {b.n_robots} WHEELS messages")
            b.set_wheel_speeds([m.decode(data[i:i + size], expect=m.WHEELS).values
                                for i in range(0, len(data), size)])
            return b"ok"
        if service == "clock":
            if data:
                (dt,) = struct.unpack("<d", data)
                b.advance(dt)
            return struct.pack("<d", b.time())
        if service == "place":
            (robot,) = struct.unpack_from("<I", data)
            b.place(robot, m.decode(data[4:], expect=m.POSE).values)
            return b"ok"
        raise ValueError(f"unknown service {service}")

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)
        for queryable in self._queryables.values():
            queryable.undeclare()


class BusBackend(Backend):
    """The backend served by robot node ``node``, reached through ``session``."""

    name = "bus"

    def __init__(self, session, node: str, timeout: float = 5.0):
        self.session, self.node, self.timeout = session, node, timeout
        info = json.loads(self._call("robots"))
        self._ids = tuple(info["ids"])
        self.remote_name = info["name"]
        self.capabilities = frozenset(info["capabilities"])
        self.unsupported = MappingProxyType({k: f"{v} (remote {info['name']} backend)"
                                             for k, v in info["unsupported"].items()})
        self._seq = 0
        self._closed = False

    def close(self) -> None:
        """Stop the remote robots (if the node is still there); the session belongs to the caller."""
        if self._closed:
            return
        self._closed = True
        try:
            self.stop()
        except (BusError, RuntimeError):
            pass

    def _call(self, service: str, payload: bytes | None = None) -> bytes:
        key = node_key(self.node, service)
        reply = first_reply(self.session, key, payload, self.timeout)
        if reply is None:
            raise BusError(f"no robot node answered on {key} within {self.timeout} s")
        if reply.ok is None:
            text = reply.err.payload.to_string()
            kind, _, why = text.partition(": ")
            if kind == "NotSupported":
                raise NotSupported(why)
            if kind in ("ValueError", "IndexError", "MessageError"):
                raise ValueError(f"{key}: {why}")
            raise BusError(f"{key}: {text}")
        return reply.ok.payload.to_bytes()

    @property
    def robot_ids(self) -> tuple[str, ...]:
        return self._ids

    def _records(self, service: str, kind: int) -> np.ndarray:
        data = self._call(service)
        size = m.HEADER.size + m.BODIES[kind].size
        return np.array([m.decode(data[i:i + size], expect=kind).values for i in range(0, len(data), size)])

    def read_proximity(self) -> np.ndarray:
        return self._records("ir", m.IR).astype(np.int32).reshape(self.n_robots, -1)

    def _apply_wheel_speeds(self, speeds: np.ndarray) -> None:
        self._seq += 1
        payload = b"".join(m.encode(m.WHEELS, self._seq, 0.0, np.rint(row).astype(int)) for row in speeds)
        self._call("wheels", payload)

    def time(self) -> float:
        return struct.unpack("<d", self._call("clock"))[0]

    def advance(self, dt: float) -> None:
        self._call("clock", struct.pack("<d", float(dt)))

    def poses(self) -> np.ndarray:
        if TRUE_POSES not in self.capabilities:
            raise self.not_supported(TRUE_POSES)
        return self._records("poses", m.POSE)

    def place(self, robot: int, pose) -> None:
        if PLACE not in self.capabilities:
            raise self.not_supported(PLACE)
        self._call("place", struct.pack("<I", robot) + m.encode(m.POSE, 0, 0.0, pose))
