"""The reward observer as a bus node: poses in, DA out (docs/bus.md, "Nodes").

Subscribes ``epuck/*/*/pose`` (simulator truth or the overhead tracker's filtered poses; the
observer cannot tell), judges every pair of robots of each configured arena with
chains.observer.RewardObserver and publishes each robot's DA on its ``da`` key. Control (JSON
queries on ``epuck/node/<name>/control``): ``configure`` (the robot key prefixes of each arena,
or of each pair, task parameters, clock), ``reset`` and ``outcomes``; both take ``after``: a
tick whose poses must be judged first, which keeps a lockstep run in the in-process order.

- lockstep: pose messages of sequence s from every robot -> judged at t = s * tick_s -> one
  DA message of sequence s per robot, zero included (the controllers wait for it);
- wall clock: the latest pose of each robot is judged every tick_s; only deliveries are sent.
"""
from __future__ import annotations

import math
import time

import numpy as np

from controller import messages as m
from controller.bus import Refused, control_command, publisher, query_payload, reply_exception, reply_json
from controller.inbox import Inbox, drained, guarded
from controller.topics import alive_key, topic

from .observer import OUTCOME_CRASH, OUTCOME_DANCE, RewardObserver, TaskParams

KIND = {OUTCOME_DANCE: "dance", OUTCOME_CRASH: "crash"}
OPS = ("configure", "reset", "outcomes", "resync", "status", "stop")


def control_key(name: str) -> str:
    return f"epuck/node/{name}/control"


def configured_arenas(cmd: dict) -> list:
    """The robot prefixes of each arena from a configure command: ``arenas`` (groups of R >= 2, the
    same R in every arena) or ``pairs`` (groups of 2, one pair per arena)."""
    if ("arenas" in cmd) == ("pairs" in cmd):
        raise ValueError("configure needs either 'arenas' (lists of robot prefixes) or 'pairs', not both")
    key = "arenas" if "arenas" in cmd else "pairs"
    groups = cmd[key]
    if not isinstance(groups, (list, tuple)) or not groups or not all(isinstance(g, (list, tuple)) for g in groups):
        raise ValueError(f"{key} must be a non-empty list of lists of robot prefixes")
    sizes = {len(g) for g in groups}
    if key == "pairs" and sizes != {2}:
        raise ValueError("pairs must be a non-empty list of [robot prefix, robot prefix]")
    if len(sizes) != 1 or min(sizes) < 2:
        raise ValueError(f"arenas must each list the same number (>= 2) of robot prefixes, got sizes {sorted(sizes)}")
    robots = [r for g in groups for r in g]
    if not all(isinstance(r, str) for r in robots) or len(set(robots)) != len(robots):
        raise ValueError(f"{key}: every robot prefix must be a string, and appear once")
    return [tuple(g) for g in groups]


class ObserverNode:
    def __init__(self, session, name: str = "observer"):
        self.session, self.name = session, name
        self.inbox = Inbox(session)
        self.inbox.subscribe("epuck/*/*/pose", "pose")
        self.inbox.serve(control_key(name), "control")
        self._da_pubs: dict = {}
        self.observer = None
        self.lockstep, self.judged = True, 0
        self._deferred: list = []                     # control queries waiting for a tick to be judged
        self.dropped = 0
        self._stop = False
        self._token = session.liveliness().declare_token(alive_key("observer", name))

    def configure(self, cmd: dict) -> dict:
        arenas = configured_arenas(cmd)
        self.tick_s = float(cmd.get("tick_s", 0.1))
        self.lockstep = bool(cmd.get("lockstep", True))
        self.clock_scale = float(cmd.get("clock_scale", 1.0))   # wall clock: judge every tick_s / clock_scale
        self.observer = RewardObserver(len(arenas), TaskParams(**cmd.get("task", {})), self.tick_s,
                                       robots_per_arena=len(arenas[0]))
        self.by_pairs = "pairs" in cmd
        self.robots = [r for arena in arenas for r in arena]
        self._index = {topic(r, "pose"): i for i, r in enumerate(self.robots)}
        for pub in self._da_pubs.values():
            pub.undeclare()
        self._da_pubs = {r: publisher(self.session, topic(r, "da")) for r in self.robots}
        self.judged = int(cmd.get("tick0", 0))        # last judged sequence
        self._poses: dict[int, dict] = {}
        self._latest = np.full((len(self.robots), 3), np.nan)
        self._latest_t = -np.inf
        self._last_judged_t = -np.inf
        self._next = time.monotonic() + self.tick_s / self.clock_scale
        self.outcomes: list = []                      # (sequence, pair, "dance" | "crash", da, t)
        pairs = len(arenas) * len(self.observer.pairs)
        return {"ok": True, "pairs": pairs} if self.by_pairs else {"ok": True, "arenas": len(arenas), "pairs": pairs}

    # ---- the loop ------------------------------------------------------------
    def run(self, should_stop=lambda: False) -> None:
        while not (self._stop or should_stop()):
            timeout = 0.05
            if self.observer is not None and not self.lockstep:
                timeout = max(0.0, self._next - time.monotonic())
            item = self.inbox.get(timeout=timeout)
            if item is not None:
                guarded(self.handle, *item)
            if self.observer is not None and not self.lockstep and time.monotonic() >= self._next:
                self._next = max(self._next + self.tick_s / self.clock_scale, time.monotonic())
                self._judge_on_grid()

    def handle(self, tag: str, key: str, item) -> None:
        if tag == "pose":
            self._on_pose(key, item)
        else:
            self._on_control(key, item)

    def _on_pose(self, key: str, data: bytes) -> None:
        if self.observer is None or key not in self._index:
            return
        try:
            msg = m.decode(data, expect=m.POSE)
        except m.MessageError:
            self.dropped += 1
            return
        robot = self._index[key]
        if not self.lockstep:
            self._latest[robot] = msg.values
            self._latest_t = max(self._latest_t, msg.t)
            return
        if msg.seq <= self.judged:
            return
        self._poses.setdefault(msg.seq, {})[robot] = msg.values
        while (ready := self._poses.get(self.judged + 1)) is not None and len(ready) == len(self.robots):
            s = self.judged + 1
            del self._poses[s]
            self._judge(s, round(s * self.tick_s, 6), np.array([ready[i] for i in range(len(self.robots))]))
        self._serve_deferred()

    def _judge_on_grid(self) -> None:
        """Wall clock: judge the latest poses at the next multiple of tick_s on the poses' own clock (the
        tracker's capture time), as the simulator's observer does, so dance windows and repeated rewards
        see evenly spaced samples whatever the camera's frame times."""
        if not np.isfinite(self._latest).all():
            return
        grid = math.floor(self._latest_t / self.tick_s + 1e-9) * self.tick_s
        if grid > self._last_judged_t + 1e-9:
            self._last_judged_t = grid
            self._judge(0, round(grid, 6), self._latest)

    def _judge(self, seq: int, t: float, poses: np.ndarray) -> None:
        obs = self.observer
        judged = obs.update(t, poses.reshape(obs.n_arenas, obs.robots_per_arena, 3))
        self.judged = max(self.judged, seq)
        outcome, pair_da = judged.pair_outcome.ravel(), judged.pair_da.ravel()   # pair index: arena * P + pair
        for k in np.flatnonzero(outcome):
            if outcome[k] in KIND:
                self.outcomes.append((seq, int(k), KIND[int(outcome[k])], float(pair_da[k]), t))
        for robot, da in zip(self.robots, judged.robot_da.ravel().tolist()):
            if self.lockstep or da != 0.0:
                self._da_pubs[robot].put(m.encode(m.DA, seq, t, [da]))

    # ---- control ---------------------------------------------------------------
    def _on_control(self, key: str, query) -> None:
        try:
            cmd = control_command(query_payload(query))
            op = cmd.get("op")
            if op not in OPS:
                raise Refused("unknown_op", f"unknown control op {op!r}; known: {', '.join(OPS)}")
            if op not in ("configure", "status", "stop") and self.observer is None:
                raise Refused("not_configured", "the observer is not configured yet")
        except (ValueError, TypeError) as exc:
            with query:
                reply_exception(query, exc)
            return
        self._deferred.append((key, query, cmd))
        self._serve_deferred()

    def _serve_deferred(self) -> None:
        waiting = []
        for key, query, cmd in self._deferred:
            if self.observer is not None and self.lockstep and int(cmd.get("after", 0)) > self.judged:
                waiting.append((key, query, cmd))
                continue
            with query:
                try:
                    reply_json(query, key, self._apply(cmd))
                except (ValueError, TypeError, KeyError) as exc:
                    reply_exception(query, exc)
        self._deferred = waiting

    def _apply(self, cmd: dict) -> dict:
        op = cmd["op"]
        if op == "configure":
            return self.configure(cmd)
        if op == "reset":
            if "pairs" in cmd and not self.by_pairs:
                raise ValueError("reset: this observer was configured with arenas; reset takes 'arenas'")
            self.observer.reset(cmd.get("arenas", cmd.get("pairs")))
            return {"ok": True}
        if op == "outcomes":
            return {"ok": True, "outcomes": drained(self, "outcomes", cmd.get("clear", False))}
        if op == "resync":               # after a fault: the clock restarts at a fresh tick; nothing pending
            self.judged = int(cmd["tick0"])
            self._poses.clear()
            return {"ok": True}
        if op == "stop":
            self._stop = True
            return {"ok": True}
        return {"ok": True, "node": "observer", "judged": getattr(self, "judged", None), "dropped": self.dropped}

    def close(self) -> None:
        self._token.undeclare()
        self.inbox.close()
        for pub in self._da_pubs.values():
            pub.undeclare()
