"""A controller node: one agent's brain and behaviours on the bus (docs/bus.md, "Nodes").

Subscribes the robot's ``ir`` and ``da``, publishes ``wheels``, ``event`` and ``status``, serves
``brain`` (get/set, virtual agent replacement) and ``control`` (JSON commands), and declares the
liveliness token ``epuck/alive/controller/<arena>/<robot>``. Everything is handled by one loop
(controller.bus.inbox), so a new neural state lands between two ticks.

Two clocks, one code path:

- **lockstep** (simulated robots): IR message ``k`` is answered only once the observer's DA
  message ``k`` has arrived (the observer publishes one per tick, zero included; tick ``tick0``
  needs none), so every agent sees exactly what it would in-process;
- **wall clock** (real robots): each IR message is answered at once with the DA delivered since
  the previous tick.

Presence: when the robot's liveliness token vanishes, or (wall clock) no IR has come for
``stale_s``, the controller stops ticking (so it stops learning; its state is kept as it was),
commands zero wheel speed and reports ``paused``; fresh IR resumes it.
"""
from __future__ import annotations

import dataclasses
import json
import time

import numpy as np

from . import messages as m
from ..agent import EVENT_LETTER, Agents, Decoupling
from ..behaviours import ActionParams
from ..epuck import MAX_WHEEL_SPEED
from .session import Refused, answer_brain_query, control_command, publisher, query_payload, reply_exception, reply_json
from .inbox import Inbox, drained, guarded
from ..params import BrainParams
from .topics import alive_key, robot_prefix, topic

OPS = ("configure", "reset_body", "hold", "events", "resync", "status", "stop")


def action_params_from_dict(data: dict) -> ActionParams:
    names = {f.name for f in dataclasses.fields(ActionParams)}
    unknown = set(data) - names
    if unknown:
        raise ValueError(f"unknown action parameter(s): {', '.join(sorted(unknown))}")
    return ActionParams(**{k: tuple(v) if isinstance(v, list) else v for k, v in data.items()})


class ControllerNode:
    def __init__(self, session, robot_id: str, arena: str | None = None, lockstep: bool = True,
                 stale_s: float = 1.0, kind: str = "learner", seed: int = 0, learning: bool = True,
                 brain_params: BrainParams | None = None, action_params: ActionParams | None = None,
                 hold: bool = False):
        self.prefix = robot_prefix(robot_id, arena)
        self.name = self.prefix[len("epuck/"):]
        self.lockstep, self.stale_s = lockstep, stale_s
        self.inbox = Inbox(session)
        for name in ("ir", "da"):
            self.inbox.subscribe(topic(self.prefix, name), name)
        self.inbox.serve(topic(self.prefix, "brain"), "brain")
        self.inbox.serve(topic(self.prefix, "control"), "control")
        self.inbox.watch(alive_key("robot", self.name), "robot")
        self._pub = {name: publisher(session, topic(self.prefix, name))
                     for name in ("wheels", "event", "status")}
        self.dropped = 0                       # malformed messages (logged in status, never applied)
        self.paused: str | None = "waiting for the robot"
        self.robot_present = False
        self._last_ir = time.monotonic()
        self._stop = False
        self.configure({"kind": kind, "seed": seed, "learning": learning,
                        "brain": (brain_params or BrainParams()).to_dict(),
                        "action": dataclasses.asdict(action_params or ActionParams()), "hold": hold})
        self._token = session.liveliness().declare_token(alive_key("controller", self.name))

    # ---- commands ------------------------------------------------------------
    def configure(self, cmd: dict) -> dict:
        """A new agent on this robot: kind, seed, learning, brain and action parameters, decoupling (a
        population's: {"dance_max_s", "release_s"}, or none), first tick. A lockstep tick up to ``tick0``
        takes no DA: a verdict judged before the agent came is not its own."""
        kind = cmd.get("kind", "learner")
        decouple = cmd.get("decouple")
        if decouple is not None and (not isinstance(decouple, dict) or set(decouple) - {"dance_max_s", "release_s"}):
            raise ValueError("decouple takes {\"dance_max_s\": s, \"release_s\": s}")
        agents = Agents([kind], [int(cmd.get("seed", 0))], learning=bool(cmd.get("learning", True)),
                        brain_params=BrainParams.from_dict(cmd["brain"]) if "brain" in cmd else None,
                        action_params=action_params_from_dict(cmd.get("action", {})),
                        decoupling=Decoupling(**decouple) if decouple is not None else None)
        self.agents, self.kind = agents, kind
        self.tick0 = int(cmd.get("tick0", 0))
        self.held = bool(cmd.get("hold", False))
        self._ir, self._da, self._da_sum = {}, {}, 0.0
        self.events: list = []             # (tick, letter, time of its IR reading) of every response since configure
        self.ticks = 0
        return {"ok": True, "kind": kind}

    def _control(self, cmd: dict) -> dict:
        op = cmd.get("op")
        if op == "configure":
            return self.configure(cmd)
        if op == "reset_body":
            self.agents.reset_body()
            return {"ok": True}
        if op == "hold":                 # while someone else drives the robot (homing): no ticks, no commands
            self.held = bool(cmd.get("hold", True))
            self._da_sum = 0.0
            return {"ok": True, "held": self.held}
        if op == "events":
            return {"ok": True, "events": drained(self, "events", cmd.get("clear", False))}
        if op == "resync":               # after a fault: the clock restarts at a fresh tick; nothing pending
            self.tick0 = int(cmd["tick0"])
            self._ir, self._da = {}, {}
            return {"ok": True}
        if op == "status":
            return {"ok": True, **self.status()}
        if op == "stop":
            self._stop = True
            return {"ok": True}
        raise Refused("unknown_op", f"unknown control op {op!r}; known: {', '.join(OPS)}")

    def status(self) -> dict:
        return {"node": "controller", "robot": self.name, "kind": self.kind, "ticks": self.ticks,
                "state": "paused" if self.paused else "held" if self.held else "running", "reason": self.paused, "dropped": self.dropped,
                "lockstep": self.lockstep}

    # ---- the loop ------------------------------------------------------------
    def run(self, should_stop=lambda: False) -> None:
        while not (self._stop or should_stop()):
            item = self.inbox.get(timeout=0.05)
            if item is not None:
                guarded(self.handle, *item)
            self._check_presence()

    def handle(self, tag: str, key: str, item) -> None:
        if tag == "ir":
            self._on_ir(item)
        elif tag == "da":
            self._on_da(item)
        elif tag == "robot":
            self.robot_present = item
            if not item:
                self._pause("the robot node vanished (liveliness)")
        else:
            with item:
                if tag == "brain":
                    answer_brain_query(item, topic(self.prefix, "brain"), self.agents.brain)
                else:
                    try:
                        reply = self._control(control_command(query_payload(item)))
                    except (ValueError, TypeError, KeyError) as exc:
                        reply_exception(item, exc)
                    else:
                        reply_json(item, key, reply)

    def _decode(self, data: bytes, kind: int):
        try:
            return m.decode(data, expect=kind)
        except m.MessageError:
            self.dropped += 1
            return None

    def _on_ir(self, data: bytes) -> None:
        msg = self._decode(data, m.IR)
        if msg is None:
            return
        self._last_ir = time.monotonic()
        if self.paused:
            self._resume()
        if self.held:
            return
        if self.lockstep:
            self._ir[msg.seq] = msg
            self._tick_ready()
        else:
            da, self._da_sum = self._da_sum, 0.0
            self._tick(msg, da)

    def _on_da(self, data: bytes) -> None:
        msg = self._decode(data, m.DA)
        if msg is None:
            return
        if self.lockstep:
            self._da[msg.seq] = self._da.get(msg.seq, 0.0) + msg.values[0]
            self._tick_ready()
        elif not (self.paused or self.held):
            self._da_sum += msg.values[0]

    def _tick_ready(self) -> None:
        while self._ir:
            k = min(self._ir)
            if k > self.tick0 and k not in self._da:
                return
            da = self._da.pop(k, 0.0)
            self._tick(self._ir.pop(k), da if k > self.tick0 else 0.0)
            for old in [s for s in self._da if s < k]:
                del self._da[old]

    def _tick(self, msg, da: float) -> None:
        raw = np.asarray(msg.values, dtype=np.float64).reshape(1, -1)
        wheels = self.agents.tick(raw, np.array([da]))[0]
        self.ticks += 1
        event = int(self.agents.events[0])
        if event:
            self.events.append((msg.seq, EVENT_LETTER[event], msg.t))
            self._pub["event"].put(m.encode(m.EVENT, msg.seq, msg.t, [event]))
        command = np.clip(np.rint(wheels), -MAX_WHEEL_SPEED, MAX_WHEEL_SPEED).astype(int)
        self._pub["wheels"].put(m.encode(m.WHEELS, msg.seq, msg.t, command))

    def _check_presence(self) -> None:
        if not self.lockstep and not self.paused and time.monotonic() - self._last_ir > self.stale_s:
            self._pause(f"no IR reading for {self.stale_s} s")

    def _pause(self, reason: str) -> None:
        if self.paused:
            return
        self.paused = reason
        self._pub["wheels"].put(m.encode(m.WHEELS, 0, 0.0, [0, 0]))
        self._da_sum = 0.0
        self._publish_status()

    def _resume(self) -> None:
        self.paused = None
        self.agents.reset_body()           # the sensor history from before the gap means nothing now
        self._publish_status()

    def _publish_status(self) -> None:
        self._pub["status"].put(json.dumps(self.status()).encode())

    def close(self) -> None:
        self._token.undeclare()
        self.inbox.close()
        for pub in self._pub.values():
            pub.undeclare()
