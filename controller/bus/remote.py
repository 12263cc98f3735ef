"""A backend over the bus: a robot node serves any backend; BusBackend drives it through the same contract.

Node-level services (queryables), for a node named N (docs/bus.md, "Robot node"):

    epuck/node/N/robots    -> JSON {ids, prefixes, name, capabilities, unsupported}
    epuck/node/N/ir        -> the IR messages of every robot, concatenated in robot order
    epuck/node/N/wheels    <- the WHEELS messages of every robot, concatenated; reply {"ok": true}
    epuck/node/N/clock     <- empty: the time; or an f64 dt: advance by dt; reply the time as f64
    epuck/node/N/poses     -> POSE messages, concatenated (if the backend has true poses)
    epuck/node/N/place     <- u32 robot + POSE message; reply {"ok": true}
    epuck/node/N/step      <- u32 tick k + f64 dt: lockstep tick (below); reply the POSE messages after it
    epuck/node/N/reset     <- JSON {"place": [[robot, x, y, heading], ...], "stop": true}; reply {"ok": true}
    epuck/node/N/configure <- JSON handed to the node's ``rebuild`` (a new simulated world); reply {"ok": true}

A refusal is an error reply in the bus's one format (controller.bus.session.reply_error, docs/bus.md).

Per robot it also speaks the robot topics (``epuck/<arena>/<robot>/ir|pose|wheels``) and holds
the liveliness token ``epuck/alive/robot/<arena>/<robot>``:

- **lockstep** (``step``): publish IR message k of every robot, wait for every robot's WHEELS
  message k (from its controller node), apply them, advance dt, publish the poses (sequence
  k + 1) and reply with them. A controller that does not answer within ``step_timeout`` s
  fails the step with an error naming it, and the robots are stopped: nothing hangs.
- **wall clock** (``stream_period_s``): every period, publish every robot's IR (and pose);
  apply each WHEELS message as it arrives.

Everything is handled by one thread in arrival order (controller.bus.inbox), so a wheel command
always lands before a later advance: a simulated world stays deterministic over the bus.
"""
from __future__ import annotations

import json
import struct
import threading
import time
from types import MappingProxyType

import numpy as np
import zenoh

from . import messages as m
from ..backend import DETERMINISTIC, PLACE, TRUE_POSES, Backend, NotSupported
from .session import error_of, first_reply, publisher, query_payload, reply_error, reply_exception
from .inbox import Inbox, guarded
from .topics import alive_key, robot_prefix, topic

SERVICES = ("robots", "ir", "wheels", "clock", "poses", "place", "step", "reset", "configure")
STEP = struct.Struct("<Id")
PLACE_INDEX = struct.Struct("<I")
CLOCK = struct.Struct("<d")
OK = b'{"ok": true}'
JSON_REPLIES = ("robots", "wheels", "place", "reset", "configure")


class BusError(RuntimeError):
    """A remote robot node that did not answer, or answered with an error."""


def node_key(node: str, service: str) -> str:
    return f"epuck/node/{node}/{service}"


def records(kind: int, seq: int, t: float, rows) -> bytes:
    return b"".join(m.encode(kind, seq, t, row) for row in rows)


def split_records(data: bytes, kind: int) -> list:
    size = m.HEADER.size + m.BODIES[kind].size
    if len(data) % size:
        raise m.MessageError(f"{len(data)} bytes is not a whole number of {m.NAMES[kind]} messages")
    return [m.decode(data[i:i + size], expect=kind) for i in range(0, len(data), size)]


class RobotNode:
    """Serves ``backend`` under node name ``name`` on ``session`` from a thread of its own.

    ``rebuild(config) -> Backend`` (optional) makes the ``configure`` service replace the
    backend (a simulated world with new seeds); ``arena`` names the arena of robot ids
    without one (real robots).
    """

    def __init__(self, session, backend: Backend, name: str, arena: str | None = None, rebuild=None,
                 stream_period_s: float | None = None, step_timeout: float = 10.0):
        self.backend, self.name, self.arena = backend, name, arena
        self._rebuild, self.period, self.step_timeout = rebuild, stream_period_s, step_timeout
        self.session = session
        self.inbox = Inbox(session)
        for s in SERVICES:
            self.inbox.serve(node_key(name, s), s)
        self._seq = 0
        self._pending_step = None
        self._declare_robots()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, name=f"robot-node-{name}", daemon=True)
        self._thread.start()

    def _declare_robots(self) -> None:
        b = self.backend
        self.prefixes = [robot_prefix(r, self.arena) for r in b.robot_ids]
        self._index = {topic(p, "wheels"): i for i, p in enumerate(self.prefixes)}
        for key in self._index:
            self.inbox.subscribe(key, "wheel-topic")
        self._pub_ir = [publisher(self.session, topic(p, "ir")) for p in self.prefixes]
        self._pub_pose = [publisher(self.session, topic(p, "pose")) for p in self.prefixes]
        self._tokens = [self.session.liveliness().declare_token(alive_key("robot", p[len("epuck/"):]))
                        for p in self.prefixes]
        self._speeds = np.zeros((b.n_robots, 2))
        self._wheels_in: dict[int, np.ndarray] = {}

    # ---- the loop ------------------------------------------------------------
    def _serve(self) -> None:
        next_sample = time.monotonic()
        while not self._stop.is_set():
            wait = 0.05 if self.period is None else max(0.0, next_sample - time.monotonic())
            item = self.inbox.get(timeout=wait)
            if item is not None:
                guarded(self._handle, *item)
            if self._pending_step is not None and time.monotonic() > self._pending_step[3]:
                self._fail_step()
            if self.period is not None and time.monotonic() >= next_sample:
                next_sample = max(next_sample + self.period, time.monotonic())   # late: skip, never burst
                guarded(lambda *_: self._stream_sample(), "stream", self.name, None)

    def _handle(self, tag: str, key: str, item) -> None:
        if tag == "wheel-topic":
            self._on_wheels(self._index[key], item)
            return
        if tag == "step":
            self._start_step(item)
            return
        with item:
            try:
                reply = self._answer(tag, query_payload(item))
            except (ValueError, NotSupported, IndexError, KeyError, TypeError, struct.error) as exc:
                reply_exception(item, ValueError(f"{tag}: {exc}") if isinstance(exc, struct.error) else exc)
            else:
                item.reply(key, reply, encoding=zenoh.Encoding.APPLICATION_JSON if tag in JSON_REPLIES
                           else zenoh.Encoding.APPLICATION_OCTET_STREAM)

    def _answer(self, service: str, data: bytes) -> bytes:
        b, t = self.backend, self.backend.time()
        self._seq += 1
        if service == "robots":
            return json.dumps({"ids": list(b.robot_ids), "name": b.name, "capabilities": sorted(b.capabilities),
                               "unsupported": dict(b.unsupported), "prefixes": self.prefixes}).encode()
        if service == "ir":
            return records(m.IR, self._seq, t, b.read_proximity())
        if service == "poses":
            return records(m.POSE, self._seq, t, b.poses())
        if service == "wheels":
            msgs = split_records(data, m.WHEELS)
            if len(msgs) != b.n_robots:
                raise ValueError(f"expected {b.n_robots} WHEELS messages")
            b.set_wheel_speeds([msg.values for msg in msgs])
            return OK
        if service == "clock":
            if data:
                (dt,) = CLOCK.unpack(data)
                b.advance(dt)
            return CLOCK.pack(b.time())
        if service == "place":
            (robot,) = PLACE_INDEX.unpack_from(data)
            if not 0 <= robot < b.n_robots:
                raise IndexError(f"robot index {robot} out of range: this node serves {b.n_robots} robots")
            b.place(robot, m.decode(data[PLACE_INDEX.size:], expect=m.POSE).values)
            return OK
        if service == "reset":
            cmd = json.loads(data)
            for robot, *pose in cmd.get("place", []):
                b.place(int(robot), pose)
            if cmd.get("stop", True):
                b.stop()
                self._speeds[:] = 0.0
            return OK
        if service == "configure":
            return self._configure(json.loads(data))
        raise ValueError(f"unknown service {service}")

    def _configure(self, config: dict) -> bytes:
        if self._rebuild is None:
            raise ValueError(f"robot node {self.name} serves fixed robots; it cannot be reconfigured")
        backend = self._rebuild(config)
        if tuple(backend.robot_ids) != tuple(self.backend.robot_ids):
            backend.close()
            raise ValueError("a reconfigured world must keep the same robot ids")
        self.backend.close()
        self.backend = backend
        self._speeds[:] = 0.0
        self._wheels_in.clear()
        return OK

    # ---- robot topics ----------------------------------------------------------
    def _on_wheels(self, robot: int, data: bytes) -> None:
        try:
            msg = m.decode(data, expect=m.WHEELS)
        except m.MessageError:
            return                                   # a malformed command moves nothing
        if self._pending_step is not None:
            if msg.seq == self._pending_step[1]:
                self._wheels_in[robot] = np.asarray(msg.values, dtype=np.float64)
                if len(self._wheels_in) == self.backend.n_robots:
                    self._finish_step()
            return
        if self.period is not None:                  # wall clock: apply at once
            self._speeds[robot] = msg.values
            self.backend.set_wheel_speeds(self._speeds)

    def _publish_ir(self, seq: int, t: float) -> None:
        for pub, row in zip(self._pub_ir, self.backend.read_proximity()):
            pub.put(m.encode(m.IR, seq, t, row))

    def _publish_poses(self, seq: int, t: float) -> bytes:
        if TRUE_POSES not in self.backend.capabilities:
            return b""
        out = []
        for pub, row in zip(self._pub_pose, self.backend.poses()):
            out.append(m.encode(m.POSE, seq, t, row))
            pub.put(out[-1])
        return b"".join(out)

    def _start_step(self, query) -> None:
        try:
            k, dt = STEP.unpack(query_payload(query))
        except struct.error:
            with query:
                reply_error(query, "invalid_request", f"a step request is {STEP.size} bytes: u32 tick, f64 dt")
            return
        self._wheels_in.clear()
        self._pending_step = (query, k, dt, time.monotonic() + self.step_timeout)
        self._publish_ir(k, self.backend.time())

    def _finish_step(self) -> None:
        query, k, dt, _ = self._pending_step
        self._pending_step = None
        b = self.backend
        b.set_wheel_speeds(np.array([self._wheels_in[i] for i in range(b.n_robots)]))
        b.advance(dt)
        with query:
            query.reply(str(query.key_expr), self._publish_poses(k + 1, b.time()),
                        encoding=zenoh.Encoding.APPLICATION_OCTET_STREAM)

    def _fail_step(self) -> None:
        query, k, _, _ = self._pending_step
        self._pending_step = None
        missing = [self.prefixes[i] for i in range(self.backend.n_robots) if i not in self._wheels_in]
        self.backend.stop()
        with query:
            reply_error(query, "step_timeout", f"no wheel command for tick {k} within {self.step_timeout} s "
                                               f"from {', '.join(missing)}")

    def _stream_sample(self) -> None:
        b = self.backend
        if DETERMINISTIC in b.capabilities:
            b.advance(self.period)                   # a simulated body: its clock moves with the stream
        self._seq += 1
        t = b.time()
        self._publish_ir(self._seq, t)
        self._publish_poses(self._seq, t)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)
        for token in self._tokens:
            token.undeclare()
        for pub in self._pub_ir + self._pub_pose:
            pub.undeclare()
        self.inbox.close()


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
            code, message = error_of(reply.err)
            if code == "not_supported":
                raise NotSupported(message)
            if code in ("invalid_request", "malformed_message"):
                raise ValueError(f"{key}: {message}")
            raise BusError(f"{key}: {message}")
        return reply.ok.payload.to_bytes()

    @property
    def robot_ids(self) -> tuple[str, ...]:
        return self._ids

    def _records(self, service: str, kind: int) -> np.ndarray:
        return np.array([msg.values for msg in split_records(self._call(service), kind)])

    def read_proximity(self) -> np.ndarray:
        return self._records("ir", m.IR).astype(np.int32).reshape(self.n_robots, -1)

    def _apply_wheel_speeds(self, speeds: np.ndarray) -> None:
        self._seq += 1
        self._call("wheels", records(m.WHEELS, self._seq, 0.0, np.rint(speeds).astype(int)))

    def time(self) -> float:
        return CLOCK.unpack(self._call("clock"))[0]

    def advance(self, dt: float) -> None:
        self._call("clock", CLOCK.pack(float(dt)))

    def poses(self) -> np.ndarray:
        if TRUE_POSES not in self.capabilities:
            raise self.not_supported(TRUE_POSES)
        return self._records("poses", m.POSE)

    def place(self, robot: int, pose) -> None:
        if PLACE not in self.capabilities:
            raise self.not_supported(PLACE)
        self._call("place", PLACE_INDEX.pack(robot) + m.encode(m.POSE, 0, 0.0, pose))
