"""Pair and chain experiments in a lab: `python -m chains run pair|chain ... --lab hw_configs/<lab>/lab.toml`.

Every component is a node on the bus, as with real robots: the lab's robots through the
firmware bridge (robot node ``lab``, wall clock), the overhead tracker (Kalman-filtered poses
from marker detections), the reward observer on those poses, one controller per robot. With the
emulated lab (ports "emulated") the robots are firmware emulators on pseudo-terminals sharing one
simulated world, seen by a simulated overhead camera, on a clock ``clock_scale`` times real time:
a dry run of the whole hardware path.

Between episodes the robots drive themselves back to their start poses (controller.homing on the
tracked poses) while their controllers are held; a robot that does not get home in time "needs a
hand" (LabError). Generations switch by brain set, never by moving robots. Times in the results
are learning time (homing excluded), as in the simulated experiments.
"""
from __future__ import annotations

import dataclasses
import math
import threading
import time

import numpy as np

from controller.bus import messages as m
from controller import state_io
from controller.backend import MAX_WHEEL_SPEED
from controller.bus.session import publisher
from controller.homing import HOME, home
from controller.network import dancer_network
from controller.state import NeuralState
from controller.bus.topics import alive_key, topic

from . import nodes
from .bus_stack import BusStack
from .rig import TICK_S, EpisodeLog

HOMING_TIMEOUT_S = 60.0
POSE_LOST_S = 0.5         # a robot the tracker has not reported for this long (lab time, and wall time) is lost
TRACKER_GONE_S = 5.0      # wall seconds without any pose before an episode gives up
POSE_HICCUP_S = 2.0       # wall seconds a homing robot waits, stopped, for a pose the tracker just lost
CLEARANCE_M = 0.12        # another robot closer than this to the straight way home is in the way
DETOUR_M = 0.16           # ... and is passed at this distance (e-puck diameter 7.1 cm)


class LabError(RuntimeError):
    """The lab cannot go on by itself (a robot needs a hand)."""


class LabStack(BusStack):
    """The nodes of a lab run (lab_stack) and the experiment's handle on them: also the lab's
    configuration, its clock scale and the tracked poses."""

    def rig(self, log=print) -> "LabRig":
        return LabRig(self, log)


def lab_stack(lab_path, clock_scale: float = 1.0, stale_s: float = 2.0, clients=None) -> LabStack:
    """``clients``: over a secured router, the folder of the users' client configs (chains.bus_stack)."""
    from firmware_bridge.lab import load_runnable_lab

    lab = load_runnable_lab(lab_path, episodes=True)
    stack = LabStack([
        ("lab", nodes.lab_main, (str(lab_path),), {"clock_scale": clock_scale}, alive_key("world", "lab")),
        ("tracker", nodes.tracker_main, (str(lab_path),), {}, alive_key("tracker", lab.name)),
        ("observer", nodes.observer_main, ("observer",), {}, alive_key("observer", "observer")),
    ], robot_node="lab", controller_options={"lockstep": False, "stale_s": stale_s, "hold": True}, clients=clients)
    stack.lab, stack.clock_scale = lab, clock_scale
    stack.poses = _Poses(stack.session, stack.prefixes, clock_scale)
    return stack


class _Poses:
    """The latest tracked pose of every robot; their newest time is the lab clock."""

    def __init__(self, session, prefixes, clock_scale: float = 1.0):
        self._lock = threading.Lock()
        self._scale = clock_scale
        self._latest = {p: (-math.inf, None, -math.inf) for p in prefixes}     # (lab time, pose, wall time)
        self._subs = [session.declare_subscriber(topic(p, "pose"), lambda s, p=p: self._on(p, s.payload.to_bytes()))
                      for p in prefixes]

    def _on(self, prefix, data):
        try:
            msg = m.decode(data, expect=m.POSE)
        except m.MessageError:
            return
        with self._lock:
            if msg.t > self._latest[prefix][0]:
                self._latest[prefix] = (msg.t, msg.values, time.monotonic())

    def now(self) -> float:
        with self._lock:
            return max(t for t, _, _ in self._latest.values())

    def pose(self, prefix):
        """The robot's pose, or None when the tracker has not reported it for POSE_LOST_S of lab time."""
        with self._lock:
            _, pose, wall = self._latest[prefix]
        age_wall = time.monotonic() - wall                 # a scaled clock is no reason to lose a robot to a hiccup
        return pose if pose is not None and min(age_wall * self._scale, age_wall) <= POSE_LOST_S else None


class _BusWheels:
    """What controller.homing.home drives: the robots' wheels over the bus, on the lab clock."""

    def __init__(self, stack, prefixes):
        self.robot_ids = tuple(prefixes)
        self._stack = stack
        self._pubs = [publisher(stack.session, topic(p, "wheels")) for p in prefixes]
        self._seq = 0

    def set_wheel_speeds(self, speeds) -> None:
        self._seq += 1
        for pub, (left, right) in zip(self._pubs, np.clip(np.rint(speeds), -MAX_WHEEL_SPEED, MAX_WHEEL_SPEED).astype(int)):
            pub.put(m.encode(m.WHEELS, self._seq, self.time(), [left, right]))

    def advance(self, dt: float) -> None:
        time.sleep(dt / self._stack.clock_scale)

    def time(self) -> float:
        return self._stack.poses.now()

    def close(self) -> None:
        for pub in self._pubs:
            pub.undeclare()


def _wait_for_poses(stack, prefixes, timeout_s: float = 30.0) -> None:
    deadline = time.monotonic() + timeout_s
    while any(stack.poses.pose(p) is None for p in prefixes):
        if time.monotonic() > deadline:
            raise LabError(f"the tracker reports no pose of {', '.join(p for p in prefixes if stack.poses.pose(p) is None)}"
                           f" within {timeout_s} s (camera, markers, tracker node?)")
        time.sleep(0.01)


def _wait_lab_time(stack, prefixes, until: float) -> None:
    """Until the lab clock (the tracker's newest capture time) reaches ``until``; LabError if the
    tracker has lost every robot (the clock would stop)."""
    lost_since = None
    while stack.poses.now() < until:
        if all(stack.poses.pose(p) is None for p in prefixes):
            lost_since = lost_since or time.monotonic()
            if time.monotonic() - lost_since > TRACKER_GONE_S:
                raise LabError(f"the tracker has reported none of the robots for {TRACKER_GONE_S} s (camera, "
                               "tracker node?): the episode cannot go on")
        else:
            lost_since = None
        time.sleep(0.002)


def _detour(pose, target, others) -> list:
    """The way to ``target``: straight, or by a point beside the first other robot on the straight line."""
    p, t = np.asarray(pose[:2], float), np.asarray(target[:2], float)
    length = float(np.hypot(*(t - p)))
    if length < 1e-6:
        return [target]
    d = (t - p) / length
    perp = np.array([-d[1], d[0]])
    for other in others:
        o = np.asarray(other[:2], float)
        along, across = float((o - p) @ d), float((o - p) @ perp)
        if 0.0 < along < length + CLEARANCE_M and abs(across) < CLEARANCE_M:
            w = o - np.copysign(DETOUR_M, across if across else 1.0) * perp     # pass it on the other side
            return [(float(w[0]), float(w[1]), math.atan2(*(t - w)[::-1])), target]
    return [target]


def _pose_after_hiccup(stack, prefix, wheels, wait_s: float = POSE_HICCUP_S):
    """The robot's pose; when the tracker has just lost it, the robot is stopped and the pose
    waited for (wall seconds): a loaded tracker lags, and one late frame is no reason to give up."""
    pose = stack.poses.pose(prefix)
    if pose is None:
        wheels.set_wheel_speeds(np.zeros((1, 2)))
        deadline = time.monotonic() + wait_s
        while pose is None and time.monotonic() < deadline:
            time.sleep(0.01)
            pose = stack.poses.pose(prefix)
    return pose


def _home(stack, prefixes, starts, log) -> None:
    """Every robot back to its start pose, one at a time (the others stand still), around the others;
    a robot sitting on another's start pose goes first. LabError if one does not get home twice."""
    poses = {p: stack.poses.pose(p) for p in prefixes}
    if any(pose is None for pose in poses.values()):
        raise LabError(f"{', '.join(p for p, v in poses.items() if v is None)}: the tracker has lost it: it needs a hand")
    target = dict(zip(prefixes, starts))
    in_the_way = {p: any(np.hypot(*np.subtract(poses[p][:2], target[q][:2])) < CLEARANCE_M
                         for q in prefixes if q != p) for p in prefixes}
    for prefix in sorted(prefixes, key=lambda p: not in_the_way[p]):
        wheels = _BusWheels(stack, [prefix])
        try:
            for attempt in (1, 2):
                if attempt == 2:           # a tracker hiccup loses a pose for a moment: wait for it first
                    _wait_for_poses(stack, [prefix], TRACKER_GONE_S)
                others = [stack.poses.pose(q) for q in prefixes if q != prefix]
                pose = stack.poses.pose(prefix)
                results = [home(wheels, lambda i: _pose_after_hiccup(stack, prefix, wheels), [waypoint],
                                HOMING_TIMEOUT_S)[prefix]
                           for waypoint in (_detour(pose, target[prefix], [o for o in others if o is not None])
                                            if pose is not None else [target[prefix]])]
                if all(r.status == HOME for r in results):
                    break
                failed = next(r for r in results if r.status != HOME)
                log(f"homing attempt {attempt}: {prefix} needs a hand ({failed.reason}, "
                    f"{failed.distance_m * 1000:.0f} mm from its target)")
            else:
                raise LabError(f"{prefix} could not drive home to its start pose: it needs a hand")
        finally:
            wheels.close()


class LabRig:
    """The rig of a lab (``stack``: chains.lab_pairs.lab_stack): its robots run the pairs, as many at a
    time as it has pairs of robots; between episodes the robots drive home on the tracked poses."""
    name = "--lab"
    options = frozenset()
    recordings: list = []

    def __init__(self, stack, log=print):
        self.stack, self.log = stack, log
        self.wheels = None

    def capacity(self, n_runs: int) -> int:
        slots = len(self.stack.prefixes) // 2
        if slots < 1:
            raise ValueError("a lab needs at least two robots for a pair")
        return slots

    def start(self, layout, config, params, initial_state, label: str = "") -> None:
        stack = self.stack
        self.layout, self.config = layout, config
        self.prefixes = stack.prefixes[:len(layout.kinds)]
        self.brains = [self.prefixes[i] for i in layout.brain_robots]
        network = dancer_network()
        stack.archive_outgoing(self.prefixes, label)
        for prefix, kind, seed in zip(self.prefixes, layout.kinds, layout.agent_seeds):
            stack.configure_agent(prefix, kind, seed, config, params, hold=True)
        for row, prefix in enumerate(self.brains if initial_state is not None else []):
            stack.set_brain(prefix, state_io.to_bytes(initial_state.select([row]), network, params))
        stack.observer({"op": "configure", "pairs": [self.prefixes[2 * j: 2 * j + 2] for j in range(layout.n_runs)],
                        "task": dataclasses.asdict(config.task), "tick_s": TICK_S, "lockstep": False,
                        "clock_scale": stack.clock_scale})
        self.wheels = _BusWheels(stack, self.prefixes)
        _wait_for_poses(stack, self.prefixes)

    def episode(self, episode: int, first_tick: int, n_ticks: int, advance) -> EpisodeLog:
        stack, prefixes = self.stack, self.prefixes
        length, learn_t = n_ticks * TICK_S, first_tick * TICK_S
        starts = list(stack.lab.start_poses)
        _home(stack, prefixes, [starts[i % len(starts)] for i in range(len(prefixes))], self.log)
        stack.observer({"op": "reset"})
        for prefix in prefixes:
            stack.control(prefix, {"op": "reset_body"})
            stack.control(prefix, {"op": "events", "clear": True})
        stack.observer({"op": "outcomes", "clear": True})
        t0 = stack.poses.now()
        for prefix in prefixes:
            stack.control(prefix, {"op": "hold", "hold": False})
        _wait_lab_time(stack, prefixes, t0 + length)
        for prefix in prefixes:
            stack.control(prefix, {"op": "hold", "hold": True})
        self.wheels.set_wheel_speeds(np.zeros((len(prefixes), 2)))
        log = EpisodeLog.empty(self.layout.n_runs)
        for i, prefix in enumerate(prefixes):
            for _, letter, t in stack.control(prefix, {"op": "events", "clear": True})["events"]:
                log.responses[i].append((round(learn_t + min(length, t + TICK_S - t0), 6), letter))
        for _, k, kind, da, t in stack.observer({"op": "outcomes", "clear": True})["outcomes"]:
            log.outcomes[k].append((round(learn_t + min(length, t - t0), 6), kind, da))
        self.states = {prefix: stack.get_brain(prefix) for prefix in self.brains}
        for robot, prefix in zip(self.layout.brain_robots, self.brains):
            log.weights[robot] = state_io.from_bytes(self.states[prefix])[0].w[0]
        advance(n_ticks)
        return log

    def finish(self) -> NeuralState | None:
        self.wheels.close()
        states = [state_io.from_bytes(self.states[p])[0] for p in self.brains]
        return NeuralState.stack(states) if states else None
