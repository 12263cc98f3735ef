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
from controller.bus.session import publisher
from controller.homing import HOME, home
from controller.network import dancer_network
from controller.state import NeuralState
from controller.bus.topics import alive_key, topic

from . import nodes
from .bus_stack import BusStack
from .pair import PAIR_BRAIN, PairConfig, PairRun, agent_layout, finish_runs, in_process_only

HOMING_TIMEOUT_S = 60.0
POSE_LOST_S = 0.5         # a robot the tracker has not reported for this long (lab time, and wall time) is lost
TRACKER_GONE_S = 5.0      # wall seconds without any pose before an episode gives up
POSE_HICCUP_S = 2.0       # wall seconds a homing robot waits, stopped, for a pose the tracker just lost
CLEARANCE_M = 0.12        # another robot closer than this to the straight way home is in the way
DETOUR_M = 0.16           # ... and is passed at this distance (e-puck diameter 7.1 cm)


class LabError(RuntimeError):
    """The lab cannot go on by itself (a robot needs a hand)."""


def lab_stack(lab_path, clock_scale: float = 1.0, stale_s: float = 2.0, clients=None) -> BusStack:
    """``clients``: over a secured router, the folder of the users' client configs (chains.bus_stack)."""
    from firmware_bridge.lab import load_runnable_lab

    lab = load_runnable_lab(lab_path, episodes=True)
    stack = BusStack([
        ("lab", nodes.lab_main, (str(lab_path),), {"clock_scale": clock_scale}, alive_key("world", "lab")),
        ("tracker", nodes.tracker_main, (str(lab_path),), {}, alive_key("tracker", lab.name)),
        ("observer", nodes.observer_main, ("observer",), {}, alive_key("observer", "observer")),
    ], robot_node="lab", controller_options={"lockstep": False, "stale_s": stale_s, "hold": True}, clients=clients)
    stack.lab, stack.clock_scale = lab, clock_scale
    stack.run_pairs = run_pairs_lab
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
        for pub, (left, right) in zip(self._pubs, np.clip(np.rint(speeds), -1000, 1000).astype(int)):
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


def run_pairs_lab(stack, seeds, experts, config: PairConfig = PairConfig(), brain_params=None, progress=None,
                  partners=None, initial_state: NeuralState | None = None, label: str = "",
                  log=print) -> tuple[list[PairRun], NeuralState | None]:
    """As run_pairs, in the lab of ``stack`` (chains.lab_pairs.lab_stack): its robots run the pairs,
    as many at a time as it has pairs of robots."""
    in_process_only(config)
    seeds, kinds, agent_seeds = agent_layout(seeds, experts, partners)
    params = PAIR_BRAIN if brain_params is None else brain_params
    network = dancer_network()
    slots = len(stack.prefixes) // 2
    if slots < 1:
        raise ValueError("a lab needs at least two robots for a pair")
    rows = np.cumsum([k == "learner" for k in kinds]) - 1          # brain row of each robot's agent
    if initial_state is not None and initial_state.n_agents != int(np.sum([k == "learner" for k in kinds])):
        raise ValueError("initial_state must hold one row per learner")
    runs = [PairRun(seed=s, expert=k) for s, k in zip(seeds, kinds[::2])]
    states: dict[int, bytes] = {}
    starts = list(stack.lab.start_poses)
    episodes = math.ceil(config.t_learn_s / config.t_reset_s - 1e-9)
    for first in range(0, len(seeds), slots):
        batch = list(range(first, min(len(seeds), first + slots)))
        robots = [2 * k + j for k in batch for j in (0, 1)]
        prefixes = stack.prefixes[:len(robots)]
        stack.archive_outgoing(prefixes, label)
        for prefix, robot in zip(prefixes, robots):
            stack.configure_agent(prefix, kinds[robot], agent_seeds[robot], config, params, hold=True)
            if initial_state is not None and kinds[robot] == "learner":
                stack.set_brain(prefix, state_io.to_bytes(initial_state.select([int(rows[robot])]), network, params))
        stack.observer({"op": "configure", "pairs": [prefixes[2 * j: 2 * j + 2] for j in range(len(batch))],
                        "task": dataclasses.asdict(config.task), "tick_s": 0.1, "lockstep": False,
                        "clock_scale": stack.clock_scale})
        _run_batch(stack, [runs[k] for k in batch], prefixes, [kinds[r] for r in robots], starts, config,
                   episodes, progress, log)
        for prefix, robot in zip(prefixes, robots):
            if kinds[robot] == "learner":
                states[robot] = stack.get_brain(prefix)
    for run in runs:
        if run.episode_weights:
            run.final_weights = run.episode_weights[-1].copy()
    ordered = [state_io.from_bytes(states[r])[0] for r in sorted(states)]
    return runs, (NeuralState.stack(ordered) if ordered else None)


def _run_batch(stack, runs, prefixes, kinds, starts, config, episodes, progress, log) -> None:
    wheels = _BusWheels(stack, prefixes)
    try:
        _wait_for_poses(stack, prefixes)
        episode_ends = []
        for e in range(episodes):
            length = min(config.t_reset_s, config.t_learn_s - e * config.t_reset_s)
            _home(stack, prefixes, [starts[i % len(starts)] for i in range(len(prefixes))], log)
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
            wheels.set_wheel_speeds(np.zeros((len(prefixes), 2)))
            learn_t = e * config.t_reset_s
            for i, prefix in enumerate(prefixes):
                run = runs[i // 2]
                log_ = run.responses if i % 2 else run.agent0_responses
                for _, letter, t in stack.control(prefix, {"op": "events", "clear": True})["events"]:
                    log_.append((round(learn_t + min(length, t + 0.1 - t0), 6), e, letter))
            for _, k, kind, da, t in stack.observer({"op": "outcomes", "clear": True})["outcomes"]:
                runs[k].outcomes.append((round(learn_t + min(length, t - t0), 6), e, kind, da))
            episode_ends.append(round(learn_t + length, 6))
            for k, run in enumerate(runs):
                if kinds[2 * k + 1] == "learner":
                    run.episode_weights.append(state_io.from_bytes(stack.get_brain(prefixes[2 * k + 1]))[0].w[0])
            if progress is not None:
                progress(round(length / 0.1) * len(runs))
        finish_runs(runs, episode_ends, config)
    finally:
        wheels.close()
