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

from controller import state_io
from controller.state import NeuralState

from .pair import (PAIR_BRAIN, TICK_S, PairConfig, PairRun, agent_layout, finish_runs, start_poses,
                   tick_counts)


def _state(data: bytes) -> NeuralState:
    return state_io.from_bytes(data, "brain get")[0]


def run_pairs_bus(stack, seeds, experts, config: PairConfig = PairConfig(), brain_params=None,
                  progress=None, partners=None, initial_state: NeuralState | None = None,
                  label: str = "") -> tuple[list[PairRun], NeuralState | None]:
    """As run_pairs (no recordings); returns the runs and the brains' final states in robot order.

    Before the new agents are set, every brain on the robots is read back and archived in
    ``stack.outgoing`` (the outgoing agents of a generation switch).
    """
    seeds, kinds, agent_seeds = agent_layout(seeds, experts, partners)
    n = len(seeds)
    if 2 * n != len(stack.prefixes):
        raise ValueError(f"the bus stack serves {len(stack.prefixes)} robots; {n} pairs need {2 * n}")
    n_ticks, reset_every = tick_counts(config)
    params = PAIR_BRAIN if brain_params is None else brain_params
    prefixes = stack.prefixes
    brains = [p for p, k in zip(prefixes, kinds) if k == "learner"]

    for prefix in prefixes:
        try:
            stack.outgoing.append((label, prefix, stack.get_brain(prefix)))
        except Exception:          # an expert or a freshly started controller: nothing to archive
            pass
    stack.configure_world(seeds, config.arena_size)
    for prefix, kind, seed in zip(prefixes, kinds, agent_seeds):
        stack.control(prefix, {"op": "configure", "kind": kind, "seed": seed, "learning": config.learning,
                               "brain": params.to_dict(), "action": dataclasses.asdict(config.action),
                               "tick0": 0})
    if initial_state is not None:
        if initial_state.n_agents != len(brains):
            raise ValueError(f"initial_state holds {initial_state.n_agents} agents for {len(brains)} brains")
        from controller.network import dancer_network
        for row, prefix in enumerate(brains):
            stack.set_brain(prefix, state_io.to_bytes(initial_state.select([row]), dancer_network(), params))
    stack.observer({"op": "configure", "pairs": [prefixes[2 * k: 2 * k + 2] for k in range(n)],
                    "task": dataclasses.asdict(config.task), "tick_s": TICK_S, "lockstep": True, "tick0": 0})

    runs = [PairRun(seed=s, expert=k) for s, k in zip(seeds, kinds[::2])]
    expert_pose, learner_pose = start_poses(config)
    episode_ends = []
    for tick in range(n_ticks):
        if tick % reset_every == 0:
            stack.observer({"op": "reset", "after": tick})
            stack.reset_world([(i, expert_pose if i % 2 == 0 else learner_pose) for i in range(2 * n)])
            for prefix in prefixes:
                stack.control(prefix, {"op": "reset_body"})
        stack.step(tick, TICK_S)
        if (tick + 1) % reset_every == 0 or tick + 1 == n_ticks:
            episode_ends.append(round((tick + 1) * TICK_S, 6))
            for k, run in enumerate(runs):
                if kinds[2 * k + 1] == "learner":
                    run.episode_weights.append(_state(stack.get_brain(prefixes[2 * k + 1])).w[0])
        if progress is not None:
            progress(1)

    for i, prefix in enumerate(prefixes):
        log = runs[i // 2].responses if i % 2 else runs[i // 2].agent0_responses
        for seq, letter in stack.control(prefix, {"op": "events"})["events"]:
            log.append((round((seq + 1) * TICK_S, 6), seq // reset_every, letter))
    for seq, k, kind, da in stack.observer({"op": "outcomes", "after": n_ticks})["outcomes"]:
        runs[k].outcomes.append((round(seq * TICK_S, 6), (seq - 1) // reset_every, kind, da))
    finish_runs(runs, episode_ends, config)
    for run in runs:
        if run.episode_weights:
            run.final_weights = run.episode_weights[-1].copy()
    states = [_state(stack.get_brain(p)) for p in brains]
    return runs, (NeuralState.stack(states) if states else None)


def bus_stack_for(n_runs: int, config: PairConfig):
    from .bus_stack import BusStack
    return BusStack(n_runs, config.arena_size)

