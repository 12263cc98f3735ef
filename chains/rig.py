"""The rig an experiment runs on, and the one episode loop every experiment shares.

A rig is where the robots live: in this process (``chains.inprocess_rig``), on a simulated world
served over the bus (``chains.bus_pairs``), or on a lab floor (``chains.lab_pairs``). It knows how
to put a batch of agents on its robots, reset and run one episode, and read the brains back; the
loop (``run_episodes``) owns everything else: which runs go on the rig together, the response,
outcome and meeting logs, the weights at every episode end, success, and the final states. So an
episode means the same thing on every rig, and a change to what is logged is made once.

Times in an episode's log are learning time (seconds since the run's start, homing excluded), the
time of the tick after which the event was seen.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Protocol

import numpy as np

from controller.params import BrainParams
from controller.state import NeuralState

TICK_S = 0.1
ROBOTS_PER_ARENA = 2
KINDS = ("R", "L", "learner")

#: options of PairConfig that only some rigs implement (their default value is "off")
RIG_OPTIONS = ("crash_stall_s", "da_delay_s")


@dataclass(frozen=True)
class Layout:
    """Who is on which robot: one arena per run, robots 2k (agent0) and 2k + 1 (agent1) in run k."""
    seeds: tuple            # run seeds
    kinds: tuple            # per robot: "R" / "L" (a rule-based expert) or "learner" (a brain)
    agent_seeds: tuple      # per robot

    @classmethod
    def of(cls, seeds, experts, partners=None) -> "Layout":
        """``experts``: agent0's kind per run; ``partners``: agent1's ("learner" by default)."""
        seeds = tuple(int(s) for s in seeds)
        experts = list(experts)
        if len(experts) != len(seeds) or not set(experts) <= set(KINDS):
            raise ValueError("experts must give 'R', 'L' or 'learner' for every seed")
        partners = ["learner"] * len(seeds) if partners is None else list(partners)
        if len(partners) != len(seeds) or not set(partners) <= set(KINDS):
            raise ValueError("partners must give 'R', 'L' or 'learner' for every seed")
        kinds = tuple(k for e, p in zip(experts, partners) for k in (e, p))
        agent_seeds = tuple(s for seed in seeds for s in (2 * seed + 1, seed))   # the learner's brain: the run seed
        return cls(seeds, kinds, agent_seeds)

    @property
    def n_runs(self) -> int:
        return len(self.seeds)

    @property
    def brain_robots(self) -> list[int]:
        """The robots with a brain, in robot order (the order of every NeuralState of the layout)."""
        return [i for i, k in enumerate(self.kinds) if k == "learner"]

    def select(self, runs) -> "Layout":
        robots = [ROBOTS_PER_ARENA * k + j for k in runs for j in range(ROBOTS_PER_ARENA)]
        return Layout(tuple(self.seeds[k] for k in runs), tuple(self.kinds[i] for i in robots),
                      tuple(self.agent_seeds[i] for i in robots))

    def brain_rows(self, robots) -> list[int]:
        """Rows in a NeuralState of this layout's brains of those of ``robots`` that have one."""
        row = {r: i for i, r in enumerate(self.brain_robots)}
        return [row[r] for r in robots if r in row]


@dataclass
class EpisodeLog:
    """What the robots of a batch did in one episode (indices local to the batch)."""
    responses: list          # per robot: [(t_s, letter)] in time order
    outcomes: list           # per arena: [(t_s, "dance" | "crash" | "stall", da)] in time order
    meetings: list           # per arena: [t_s] of its first observed interaction (rigs that see it)
    weights: list            # per robot: its brain's weights at the episode's end, or None

    @classmethod
    def empty(cls, n_arenas: int) -> "EpisodeLog":
        n_robots = ROBOTS_PER_ARENA * n_arenas
        return cls([[] for _ in range(n_robots)], [[] for _ in range(n_arenas)], [[] for _ in range(n_arenas)],
                   [None] * n_robots)


class RunInterrupted(RuntimeError):
    """A rig failed after some batches were complete (a lab robot that needs a hand at pair 5 of 10):
    ``completed`` runs (the first ones) are whole, with ``finals`` their brains; ``__cause__`` is why."""

    def __init__(self, completed: int, runs: list, finals: "Finals", cause: BaseException):
        super().__init__(f"{cause} (after {completed} complete run(s))")
        self.completed, self.runs, self.finals = completed, runs, finals


class Rig(Protocol):
    """Where a batch of runs is put on robots; see the module docstring."""
    name: str                                  # in messages: "the in-process simulation", "--bus", "--lab"
    options: frozenset                         # the RIG_OPTIONS it implements
    recordings: list                           # of EpisodeRecording, for rigs that record (else empty)

    def capacity(self, n_runs: int) -> int:
        """How many runs it takes at a time."""

    def start(self, layout: Layout, config, params: BrainParams, initial_state: NeuralState | None,
              label: str) -> None:
        """Put a batch's agents on the robots: fresh brains, or ``initial_state`` (one row per brain)."""

    def episode(self, episode: int, first_tick: int, n_ticks: int, advance: Callable[[int], None]) -> EpisodeLog:
        """Reset (robots to their start poses, bodies, observer) and run one episode; ``advance(k)``
        after every k ticks done."""

    def finish(self) -> NeuralState | None:
        """End the batch: its brains' final states in robot order (None without brains)."""


@dataclass
class Finals:
    """What a batch of runs leaves besides the runs: the brains' final states and the recordings."""
    state: NeuralState | None          # one row per brain, in robot order
    recordings: list = field(default_factory=list)


def episode_lengths(config) -> list[int]:
    """Ticks of each episode: t_reset each, the last one cut at t_learn."""
    n_ticks = round(config.t_learn_s / TICK_S)
    reset_every = round(config.t_reset_s / TICK_S)
    if n_ticks < 1 or reset_every < 1 or abs(n_ticks * TICK_S - config.t_learn_s) > 1e-6:
        raise ValueError("t_learn and t_reset must be positive multiples of 0.1 s")
    return [min(reset_every, n_ticks - first) for first in range(0, n_ticks, reset_every)]


def check_options(rig: Rig, config) -> None:
    for name in RIG_OPTIONS:
        if getattr(config, name) and name not in rig.options:
            raise ValueError(f"{name} is an option of the in-process simulation; --bus and --lab runs do not support it")


def run_episodes(rig: Rig, layout: Layout, config, params: BrainParams, runs, initial_state=None, progress=None,
                 label: str = "") -> Finals:
    """Run every run of ``layout`` for config.t_learn_s on ``rig``, as many at a time as it takes,
    filling ``runs`` (one PairRun per run) in place."""
    check_options(rig, config)
    if initial_state is not None and initial_state.n_agents != len(layout.brain_robots):
        raise ValueError(f"initial_state holds {initial_state.n_agents} agents for {len(layout.brain_robots)} brains")
    lengths = episode_lengths(config)
    n = layout.n_runs
    size = max(1, rig.capacity(n))
    states = []
    for first in range(0, n, size):
        try:
            _run_batch(rig, layout, config, params, runs, list(range(first, min(n, first + size))), lengths,
                       initial_state, progress, label, states)
        except Exception as exc:
            if first == 0:
                raise
            done = runs[:first]
            _finish(done)
            raise RunInterrupted(first, done, Finals(NeuralState.stack(states) if states else None, []), exc) from exc
    _finish(runs)
    return Finals(NeuralState.stack(states) if states else None, list(rig.recordings))


def _finish(runs) -> None:
    for run in runs:
        if run.episode_weights:
            run.final_weights = run.episode_weights[-1].copy()


def _run_batch(rig, layout, config, params, runs, batch, lengths, initial_state, progress, label, states) -> None:
    """One batch of runs on the rig, start to finish; its brains' final states appended to ``states``."""
    n = layout.n_runs
    part = layout.select(batch)
    robots = [ROBOTS_PER_ARENA * k + j for k in batch for j in range(ROBOTS_PER_ARENA)]
    rows = layout.brain_rows(robots)
    rig.start(part, config, params, initial_state.select(rows) if initial_state is not None and rows else None,
              label)
    share = len(batch) / n

    def advance(ticks, share=share):
        if progress is not None:
            progress(ticks * share)

    tick = 0
    for episode, length in enumerate(lengths):
        log = rig.episode(episode, tick, length, advance)
        tick += length
        _record(log, [runs[k] for k in batch], episode)
    state = rig.finish()
    if state is not None:
        states.append(state)


def episode_ends(config) -> list[float]:
    """The learning time at the end of each episode."""
    return [round(int(t) * TICK_S, 6) for t in np.cumsum(episode_lengths(config))]


def _record(log: EpisodeLog, runs, episode: int) -> None:
    for k, run in enumerate(runs):
        agent0, agent1 = ROBOTS_PER_ARENA * k, ROBOTS_PER_ARENA * k + 1
        run.agent0_responses += [(t, episode, x) for t, x in log.responses[agent0]]
        run.responses += [(t, episode, x) for t, x in log.responses[agent1]]
        run.outcomes += [(t, episode, kind, da) for t, kind, da in log.outcomes[k]]
        run.meetings += [(episode, t) for t in log.meetings[k]]
        if log.weights[agent1] is not None:
            run.episode_weights.append(log.weights[agent1])
        if log.weights[agent0] is not None:
            run.agent0_episode_weights.append(log.weights[agent0])
