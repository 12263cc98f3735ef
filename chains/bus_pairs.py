"""The bus rig: the experiment node's side of a pair (or chain-generation) run over the bus.

The same runs as in process (chains.rig.run_episodes drives both), with every component a separate
process (chains.bus_stack): the experiment configures the nodes, sets the agents' neural states by
brain set (virtual agent replacement), resets the episodes and steps the lockstep clock; the
world, the controllers and the observer exchange IR, wheel, pose and DA messages among
themselves. Responses and outcomes are collected from the nodes at every episode end, the
brains' weights by brain get. The numbers are the in-process ones, bit for bit.
"""
from __future__ import annotations

import dataclasses
from contextlib import contextmanager

from controller import state_io
from controller.bus.session import BrainServiceError
from controller.bus.remote import BusError
from controller.state import NeuralState

from controller.network import dancer_network

from .pair import PairConfig, start_poses
from .rig import TICK_S, EpisodeLog


def _state(data: bytes) -> NeuralState:
    return state_io.from_bytes(data, "brain get")[0]


class _Clock:
    """Tick numbers of the run <-> sequence numbers on the bus (they part after a recovery)."""

    def __init__(self):
        self.segments = [(0, 0)]              # (first sequence, first tick) of each stretch

    def seq(self, tick: int) -> int:
        s0, t0 = self.segments[-1]
        return s0 + tick - t0

    def tick(self, seq: int) -> int:
        s0, t0 = max(seg for seg in self.segments if seg[0] <= seq)
        return t0 + seq - s0

    def jump(self, tick: int, seq: int) -> None:
        self.segments.append((seq, tick))


class BusRig:
    """The rig of a simulated world served over the bus (``stack``: a chains.bus_stack.BusStack).

    Before new agents are set, every brain that has lived on the robots is read back and archived
    in ``stack.outgoing`` (the outgoing agents of a generation switch). If a node vanishes mid-run
    the run pauses until it is back (chains.bus_stack restarts the nodes it started) and resumes
    with the robots at their start poses; see docs/bus.md, "Faults".
    """
    name = "--bus"
    options = frozenset()
    recordings: list = []

    def __init__(self, stack, log=print):
        self.stack, self.log = stack, log

    def capacity(self, n_runs: int) -> int:
        if 2 * n_runs != len(self.stack.prefixes):
            raise ValueError(f"the bus stack serves {len(self.stack.prefixes)} robots; {n_runs} pairs need {2 * n_runs}")
        return n_runs

    def start(self, layout, config, params, initial_state, label: str = "") -> None:
        stack = self.stack
        self.layout, self.config, self.params = layout, config, params
        self.reset_every = round(config.t_reset_s / TICK_S)
        self.n_ticks = round(config.t_learn_s / TICK_S)
        prefixes = stack.prefixes
        self.brains = [prefixes[i] for i in layout.brain_robots]
        network = dancer_network()
        stack.archive_outgoing(prefixes, label)
        self.last_states = {p: state_io.to_bytes(initial_state.select([row]), network, params)
                            for row, p in enumerate(self.brains)} if initial_state is not None else {}
        self.clock = _Clock()
        stack.configure_world(layout.seeds, config.arena_size)
        for prefix, kind, seed in zip(prefixes, layout.kinds, layout.agent_seeds):
            self._configure_agent(prefix, kind, seed, 0)
        stack.observer({"op": "configure", "pairs": [prefixes[2 * k: 2 * k + 2] for k in range(layout.n_runs)],
                        "task": dataclasses.asdict(config.task), "tick_s": TICK_S, "lockstep": True, "tick0": 0})

    def _configure_agent(self, prefix, kind, seed, tick0):
        self.stack.configure_agent(prefix, kind, seed, self.config, self.params, tick0=tick0)
        if prefix in self.last_states:
            self.stack.set_brain(prefix, self.last_states[prefix])

    def _reset_episode(self, tick):
        stack, poses = self.stack, start_poses(self.config)
        stack.observer({"op": "reset", "after": self.clock.seq(tick)})
        stack.reset_world([(i, poses[i % 2]) for i in range(len(stack.prefixes))])
        for prefix in stack.prefixes:
            stack.control(prefix, {"op": "reset_body"})

    def _recover(self, tick, error):
        stack = self.stack
        self.log(f"bus run paused at t = {tick * TICK_S:.1f} s: {error}")
        restarted = stack.wait_for_nodes()
        seq = self.clock.seq(self.n_ticks) + 1 + 10 * self.reset_every      # fresh sequence numbers, past anything sent
        self.clock.jump(tick, seq)
        if "world" in restarted:
            stack.configure_world(self.layout.seeds, self.config.arena_size)
        for prefix, kind, seed in zip(stack.prefixes, self.layout.kinds, self.layout.agent_seeds):
            if f"controller {prefix[len('epuck/'):]}" in restarted:
                self._configure_agent(prefix, kind, seed, seq)      # back to its last episode-end state
            else:
                stack.control(prefix, {"op": "resync", "tick0": seq})
        stack.observer({"op": "resync", "tick0": seq})
        self._reset_episode(tick)
        self.log(f"bus run resumed (restarted: {', '.join(restarted) or 'none'})")

    def _collect(self, log, last_seq):
        """The responses and verdicts since the last call (fetched every episode: a node that is
        restarted loses at most the current episode's)."""
        stack, clock = self.stack, self.clock
        for i, prefix in enumerate(stack.prefixes):
            for seq, letter, _ in stack.control(prefix, {"op": "events", "clear": True})["events"]:
                log.responses[i].append((round((clock.tick(seq) + 1) * TICK_S, 6), letter))
        for seq, k, kind, da, _ in stack.observer({"op": "outcomes", "after": last_seq, "clear": True})["outcomes"]:
            log.outcomes[k].append((round(clock.tick(seq) * TICK_S, 6), kind, da))

    def episode(self, episode: int, first_tick: int, n_ticks: int, advance) -> EpisodeLog:
        stack = self.stack
        log = EpisodeLog.empty(self.layout.n_runs)
        tick, end = first_tick, first_tick + n_ticks
        while tick < end:
            try:
                if tick == first_tick:
                    self._reset_episode(tick)
                stack.step(self.clock.seq(tick), TICK_S)
                if tick + 1 == end:
                    for prefix in self.brains:
                        self.last_states[prefix] = stack.get_brain(prefix)
                    self._collect(log, self.clock.seq(tick + 1))
            except (BusError, BrainServiceError) as exc:
                if not stack.node_fault():
                    raise
                self._recover(tick, exc)
                continue
            advance(1)
            tick += 1
        for robot, prefix in zip(self.layout.brain_robots, self.brains):
            log.weights[robot] = _state(self.last_states[prefix]).w[0]
        return log

    def finish(self) -> NeuralState | None:
        states = [_state(self.last_states[p]) for p in self.brains]
        return NeuralState.stack(states) if states else None


@contextmanager
def bus_stack(enabled: bool, n_runs: int, config: PairConfig, lab: str | None = None, clock_scale: float = 1.0,
              clients=None):
    """The nodes of a bus run, stopped on exit: a lockstep simulated world for ``n_runs`` pairs if
    ``enabled``, the lab of ``lab`` (chains.lab_pairs) if given, else None (in-process). ``clients``:
    over a secured router, the folder of the users' client configs (chains.bus_stack)."""
    if lab:
        from .lab_pairs import lab_stack
        with lab_stack(lab, clock_scale, clients=clients) as stack:
            yield stack
        return
    if not enabled:
        yield None
        return
    from .bus_stack import BusStack
    with BusStack.simulated(n_runs, config.arena_size, clients=clients) as stack:
        yield stack

