"""The experiment node's side of a pair (or chain-generation) run over the bus.

The same run as chains.pair.run_pairs, with every component a separate process
(chains.bus_stack): the experiment configures the nodes, sets the agents' neural states by
brain set (virtual agent replacement), resets the episodes and steps the lockstep clock; the
world, the controllers and the observer exchange IR, wheel, pose and DA messages among
themselves. Responses and outcomes are collected from the nodes at the end, the learners'
weights by brain get at every episode end. The numbers are the in-process ones, bit for bit.
"""
from __future__ import annotations

import dataclasses
from contextlib import contextmanager

from controller import state_io
from controller.bus.session import BrainServiceError
from controller.bus.remote import BusError
from controller.state import NeuralState

from .pair import (PAIR_BRAIN, TICK_S, PairConfig, PairRun, agent_layout, finish_runs, in_process_only,
                   start_poses, tick_counts)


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


def run_pairs_bus(stack, seeds, experts, config: PairConfig = PairConfig(), brain_params=None,
                  progress=None, partners=None, initial_state: NeuralState | None = None,
                  label: str = "", log=print) -> tuple[list[PairRun], NeuralState | None]:
    """As run_pairs (no recordings); returns the runs and the brains' final states in robot order.

    Before the new agents are set, every brain that has lived on the robots is read back and
    archived in ``stack.outgoing`` (the outgoing agents of a generation switch). If a node
    vanishes mid-run the run pauses until it is back (chains.bus_stack restarts the nodes it
    started) and resumes with the robots at their start poses; see docs/bus.md, "Faults".
    """
    in_process_only(config)
    seeds, kinds, agent_seeds = agent_layout(seeds, experts, partners)
    n = len(seeds)
    if 2 * n != len(stack.prefixes):
        raise ValueError(f"the bus stack serves {len(stack.prefixes)} robots; {n} pairs need {2 * n}")
    n_ticks, reset_every = tick_counts(config)
    params = PAIR_BRAIN if brain_params is None else brain_params
    prefixes = stack.prefixes
    brains = [p for p, k in zip(prefixes, kinds) if k == "learner"]
    from controller.network import dancer_network
    network = dancer_network()

    stack.archive_outgoing(prefixes, label)
    last_states = {p: state_io.to_bytes(initial_state.select([row]), network, params)
                   for row, p in enumerate(brains)} if initial_state is not None else {}
    if initial_state is not None and initial_state.n_agents != len(brains):
        raise ValueError(f"initial_state holds {initial_state.n_agents} agents for {len(brains)} brains")
    clock = _Clock()
    expert_pose, learner_pose = start_poses(config)

    def configure_agent(prefix, kind, seed, tick0):
        stack.configure_agent(prefix, kind, seed, config, params, tick0=tick0)
        if prefix in last_states:
            stack.set_brain(prefix, last_states[prefix])

    def reset_episode(tick):
        stack.observer({"op": "reset", "after": clock.seq(tick)})
        stack.reset_world([(i, expert_pose if i % 2 == 0 else learner_pose) for i in range(2 * n)])
        for prefix in prefixes:
            stack.control(prefix, {"op": "reset_body"})

    def recover(tick, error):
        log(f"bus run paused at t = {tick * TICK_S:.1f} s: {error}")
        restarted = stack.wait_for_nodes()
        seq = clock.seq(n_ticks) + 1 + 10 * reset_every      # fresh sequence numbers, past anything sent
        clock.jump(tick, seq)
        if "world" in restarted:
            stack.configure_world(seeds, config.arena_size)
        for prefix, kind, seed in zip(prefixes, kinds, agent_seeds):
            if f"controller {prefix[len('epuck/'):]}" in restarted:
                configure_agent(prefix, kind, seed, seq)      # back to its last episode-end state
            else:
                stack.control(prefix, {"op": "resync", "tick0": seq})
        stack.observer({"op": "resync", "tick0": seq})
        reset_episode(tick)
        log(f"bus run resumed (restarted: {', '.join(restarted) or 'none'})")

    stack.configure_world(seeds, config.arena_size)
    for prefix, kind, seed in zip(prefixes, kinds, agent_seeds):
        configure_agent(prefix, kind, seed, 0)
    stack.observer({"op": "configure", "pairs": [prefixes[2 * k: 2 * k + 2] for k in range(n)],
                    "task": dataclasses.asdict(config.task), "tick_s": TICK_S, "lockstep": True, "tick0": 0})

    runs = [PairRun(seed=s, expert=k) for s, k in zip(seeds, kinds[::2])]

    def collect(last_seq):
        """The responses and verdicts since the last call (fetched every episode: a node that is
        restarted loses at most the current episode's)."""
        for i, prefix in enumerate(prefixes):
            log_ = runs[i // 2].responses if i % 2 else runs[i // 2].agent0_responses
            for seq, letter, _ in stack.control(prefix, {"op": "events", "clear": True})["events"]:
                t = clock.tick(seq)
                log_.append((round((t + 1) * TICK_S, 6), t // reset_every, letter))
        for seq, k, kind, da, _ in stack.observer({"op": "outcomes", "after": last_seq, "clear": True})["outcomes"]:
            t = clock.tick(seq)
            runs[k].outcomes.append((round(t * TICK_S, 6), (t - 1) // reset_every, kind, da))

    episode_ends = []
    tick = 0
    while tick < n_ticks:
        try:
            if tick % reset_every == 0:
                reset_episode(tick)
            stack.step(clock.seq(tick), TICK_S)
            if (tick + 1) % reset_every == 0 or tick + 1 == n_ticks:
                for prefix in brains:
                    last_states[prefix] = stack.get_brain(prefix)
                collect(clock.seq(tick + 1))
        except (BusError, BrainServiceError) as exc:
            if not stack.node_fault():
                raise
            recover(tick, exc)
            continue
        if (tick + 1) % reset_every == 0 or tick + 1 == n_ticks:
            episode_ends.append(round((tick + 1) * TICK_S, 6))
            for k, run in enumerate(runs):
                if kinds[2 * k + 1] == "learner":
                    run.episode_weights.append(_state(last_states[prefixes[2 * k + 1]]).w[0])
        if progress is not None:
            progress(1)
        tick += 1

    finish_runs(runs, episode_ends, config)
    for run in runs:
        if run.episode_weights:
            run.final_weights = run.episode_weights[-1].copy()
    states = [_state(last_states[p]) for p in brains]
    return runs, (NeuralState.stack(states) if states else None)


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

