"""A population over the bus (`run population --bus`) and in a lab (`run population --lab LAB_TOML`).

The rigs of chains.population for robots that are nodes on the bus: every robot runs its agent in
its own controller node (decoupling included, controller.agent.Decoupling), the observer node
judges every pair of the one arena from poses alone, and the experiment only steps the clock (in
lockstep: the in-process numbers, bit for bit) or waits for the lab clock (a lab: wall clock), reads
the responses and verdicts back, and puts newcomers on robots. A newcomer is a controller
``configure`` on its robot: a new agent (a fresh brain, its own random walk) where the robot stands
(§7.7.4: a population of physical robots cannot be re-placed by hand); in the simulated world it may
also be moved (spawn ``random`` or ``edge``).
"""
from __future__ import annotations

import dataclasses
from contextlib import contextmanager

import numpy as np

from controller import state_io
from controller.state import NeuralState

from .rig import TICK_S


def _seq_time(seq: int, offset: int = 0) -> float:
    return round((seq + offset) * TICK_S, 6)


class _NodesRig:
    """What the bus's and the lab's population rigs share: agents configured on controller nodes,
    one observer arena, responses and verdicts read back from the nodes."""
    lockstep = True

    def __init__(self, stack):
        from controller.bus.remote import BusError
        from controller.bus.session import BrainServiceError

        self.stack = stack
        self.failures = (BusError, BrainServiceError)     # a node that stops answering

    def _configure(self, prefix, kind, seed, **extra) -> None:
        stack, config = self.stack, self.config
        stack.control(prefix, {"op": "configure", "kind": kind, "seed": int(seed), "learning": True,
                               "brain": self.params.to_dict(), "action": dataclasses.asdict(config.action),
                               "decouple": {"dance_max_s": config.dance_max_s, "release_s": config.release_s},
                               **extra})

    def _start_nodes(self, config, params, kinds, seeds, **extra) -> None:
        from .pair import PAIR_TASK

        if config.n_agents > len(self.stack.prefixes):
            raise ValueError(f"population: {config.n_agents} agents need as many robots; {self.name} has "
                             f"{len(self.stack.prefixes)}")
        self.config, self.params = config, params
        self.prefixes = self.stack.prefixes[:config.n_agents]
        self.kinds = list(kinds)
        for prefix, kind, seed in zip(self.prefixes, kinds, seeds):
            self._configure(prefix, kind, seed, **extra)
        self.stack.observer({"op": "configure", "arenas": [list(self.prefixes)],
                             "task": dataclasses.asdict(config.task or PAIR_TASK), "tick_s": TICK_S,
                             "lockstep": self.lockstep, "clock_scale": getattr(self.stack, "clock_scale", 1.0),
                             "tick0": 0})

    def _read_logs(self, after=None):
        """The responses [(seq, slot, letter, t)] and verdicts [(seq, pair, kind, t)] since the last call."""
        stack = self.stack
        events = [(seq, slot, letter, t) for slot, prefix in enumerate(self.prefixes)
                  for seq, letter, t in stack.control(prefix, {"op": "events", "clear": True})["events"]]
        query = {"op": "outcomes", "clear": True, **({"after": after} if after is not None else {})}
        outcomes = [(seq, k, kind, t) for seq, k, kind, _, t in stack.observer(query)["outcomes"]]
        return events, outcomes

    def _states(self) -> NeuralState | None:
        states = []
        for prefix, kind in zip(self.prefixes, self.kinds):
            if kind == "learner":
                states.append(state_io.from_bytes(self.stack.get_brain(prefix), "brain get")[0])
        return NeuralState.stack(states) if states else None


class BusPopulationRig(_NodesRig):
    """A simulated world served over the bus, stepped in lockstep (``stack``: a chains.bus_stack.BusStack
    of one arena with the population's robots)."""
    name = "--bus"
    can_place = True

    def start(self, config, seed, params, kinds, seeds, places) -> None:
        stack = self.stack
        stack.configure_world([seed], config.arena, robots_per_arena=config.n_agents)
        stack.reset_world(list(enumerate(places)))
        self._start_nodes(config, params, kinds, seeds, tick0=0)
        self.k = 0

    def step(self) -> np.ndarray:
        poses = self.stack.step(self.k, TICK_S)
        self.k += 1
        return np.array([p.values for p in poses[:self.config.n_agents]], dtype=np.float64)

    def collect(self):
        events, outcomes = self._read_logs(after=self.k)
        return ([(_seq_time(seq, 1), slot, letter) for seq, slot, letter, _ in sorted(events)],
                [(_seq_time(seq), k, kind) for seq, k, kind, _ in sorted(outcomes)])

    def replace(self, slot: int, kind: str, seed: int, place=None) -> None:
        # the next tick (IR sequence self.k) is the newcomer's first; the DA judged before it came is not its own
        self._configure(self.prefixes[slot], kind, seed, tick0=self.k)
        self.kinds[slot] = kind
        if place is not None:
            self.stack.reset_world([(slot, place)], stop=False)

    def finish(self) -> NeuralState | None:
        return self._states()


class LabPopulationRig(_NodesRig):
    """A lab's robots (``stack``: chains.lab_pairs.lab_stack), on the lab clock: the population starts
    where the robots stand, and a newcomer is a new agent on its robot, in place."""
    name = "--lab"
    can_place = False
    lockstep = False

    def __init__(self, stack):
        from .lab_pairs import LabError

        super().__init__(stack)
        self.failures = (*self.failures, LabError)        # ... or a robot the tracker lost, that needs a hand

    def start(self, config, seed, params, kinds, seeds, places) -> None:
        from .lab_pairs import _BusWheels, _wait_for_poses

        stack = self.stack
        self._start_nodes(config, params, kinds, seeds, hold=True)
        self.wheels = _BusWheels(stack, self.prefixes)
        _wait_for_poses(stack, self.prefixes)
        stack.observer({"op": "reset"})
        stack.observer({"op": "outcomes", "clear": True})
        for prefix in self.prefixes:
            stack.control(prefix, {"op": "events", "clear": True})
        self.t0 = stack.poses.now()
        self.k = 0
        self._last = np.array([stack.poses.pose(p) for p in self.prefixes], dtype=np.float64)
        for prefix in self.prefixes:
            stack.control(prefix, {"op": "hold", "hold": False})

    def step(self) -> np.ndarray:
        from .lab_pairs import _wait_lab_time

        self.k += 1
        _wait_lab_time(self.stack, self.prefixes, self.t0 + self.k * TICK_S)
        for i, prefix in enumerate(self.prefixes):
            pose = self.stack.poses.pose(prefix)
            if pose is not None:                 # a robot the tracker lost a moment ago: its last pose
                self._last[i] = pose
        return self._last.copy()

    def _lab_time(self, t: float, offset: float = 0.0) -> float:
        """A lab-clock time as time since the start, on the 0.1 s grid of the ticks."""
        return round(round((t - self.t0) / TICK_S) * TICK_S + offset, 6)

    def collect(self):
        events, outcomes = self._read_logs()
        return ([(self._lab_time(t, TICK_S), slot, letter) for _, slot, letter, t in sorted(events, key=lambda e: e[3])],
                [(self._lab_time(t), k, kind) for _, k, kind, t in sorted(outcomes, key=lambda o: (o[3], o[1]))])

    def replace(self, slot: int, kind: str, seed: int, place=None) -> None:
        # a configure without "hold" releases the robot at once: the newcomer drives on where the robot stands
        self._configure(self.prefixes[slot], kind, seed)
        self.kinds[slot] = kind

    def finish(self) -> NeuralState | None:
        try:
            for prefix in self.prefixes:
                self.stack.control(prefix, {"op": "hold", "hold": True})
            return self._states()
        finally:
            self.wheels.set_wheel_speeds(np.zeros((len(self.prefixes), 2)))
            self.wheels.close()


@contextmanager
def population_rig(bus: bool, lab: str | None, config, clock_scale: float = 1.0, clients=None):
    """The rig of a population run, its nodes stopped on exit: in a lab (``lab``: a lab.toml), over the
    bus (``bus``), or None (in process)."""
    if lab:
        from .lab_pairs import lab_stack
        with lab_stack(lab, clock_scale, clients=clients) as stack:
            yield LabPopulationRig(stack)
        return
    if not bus:
        yield None
        return
    from .bus_stack import BusStack
    with BusStack.simulated(1, config.arena, robots_per_arena=config.n_agents, clients=clients) as stack:
        yield BusPopulationRig(stack)


__all__ = ["BusPopulationRig", "LabPopulationRig", "population_rig"]
