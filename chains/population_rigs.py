"""The in-process rigs of a population (chains.population): one or several arenas of one simulated world.

Every rig of a population (these, and chains.population_bus's over the bus and in a lab) gives the same
calls: ``start``, ``step`` (one 0.1 s tick; the poses after it), ``collect`` (the responses and the
observer's verdicts since the last call, stamped with their times), ``replace`` (a newcomer on a robot,
moved or not) and ``finish`` (the learners' neural states). Here B populations of one config (one seed
each) share one world, one arena each, and their brains are one batch (controller.brain works on
(agents, nodes) arrays); a population alone is a batch of one. Each arena gives the numbers it gives alone.
"""
from __future__ import annotations

import numpy as np

from controller.agent import EVENT_LETTER, Agents
from controller.state import NeuralState

from .observer import OUTCOME_CRASH, OUTCOME_DANCE, RewardObserver

TICK_S = 0.1
OUTCOME_KIND = {OUTCOME_DANCE: "dance", OUTCOME_CRASH: "crash"}


class PopulationArenas:
    """The world, the agents and the observer of ``len(seeds)`` populations of ``config``; ``rigs[b]`` is
    arena b's rig. ``world``: a backend with one arena of config.n_agents robots (one seed only; default:
    a simulator made here)."""

    def __init__(self, config, seeds, world=None):
        seeds = [int(s) for s in seeds]
        if world is not None and len(seeds) != 1:
            raise ValueError("a given world serves one population")
        if world is None:
            from controller import backends
            world = backends.create("sim", n_arenas=len(seeds), robots_per_arena=config.n_agents,
                                    arena_size=config.arena, arena_seeds=seeds)
        self.config, self.world = config, world
        self._first = {}                               # each arena's first agents, until every arena has started
        self.ticks = 0
        self.n_arenas = len(seeds)
        self.logs = [([], []) for _ in seeds]          # each arena's responses and verdicts not yet collected
        self.rigs = [ArenaRig(self, b) for b in range(len(seeds))]

    def _start(self, b: int, params, kinds, seeds, places) -> None:
        from .pair import PAIR_TASK

        n = self.config.n_agents
        for i, place in enumerate(places):
            self.world.place(b * n + i, place)
        self._first[b] = (list(kinds), list(seeds))
        if len(self._first) == self.n_arenas:        # every arena's first agents are known: one batch of agents
            self.world.stop()
            first = [self._first[a] for a in range(self.n_arenas)]
            self.agents = Agents([k for kinds, _ in first for k in kinds], [s for _, seeds in first for s in seeds],
                                 brain_params=params, action_params=self.config.action,
                                 decoupling=self.config.decoupling)
            self.observer = RewardObserver(self.n_arenas, self.config.task or PAIR_TASK, TICK_S, robots_per_arena=n)
            self.da = np.zeros(self.n_arenas * n)

    def step_to(self, tick: int) -> None:
        """Every arena to ``tick`` ticks (the first arena to ask steps them all)."""
        if self.ticks >= tick:
            return
        world, agents, n = self.world, self.agents, self.config.n_agents
        t = round((self.ticks + 1) * TICK_S, 6)
        world.set_wheel_speeds(agents.tick(world.read_proximity(), self.da))
        world.advance(TICK_S)
        if np.count_nonzero(agents.events):        # (most ticks have no response: one cheap test)
            for i in np.flatnonzero(agents.events):
                self.logs[i // n][0].append((t, int(i % n), EVENT_LETTER[int(agents.events[i])]))
        self.poses = world.poses()
        judged = self.observer.update(t, self.poses.reshape(self.n_arenas, n, 3))
        self.da = judged.robot_da.reshape(-1)      # a fresh array each update: ours to change
        if np.count_nonzero(judged.pair_outcome):
            for b, outcome in enumerate(judged.pair_outcome):
                for p in np.flatnonzero(outcome):
                    if outcome[p] in OUTCOME_KIND:
                        self.logs[b][1].append((t, int(p), OUTCOME_KIND[int(outcome[p])]))
        self.ticks += 1


class ArenaRig:
    """Arena ``b`` of a PopulationArenas, as a population rig."""
    name = "in-process"
    can_place = True
    failures = ()                     # nothing here stops a run midway but a bug

    def __init__(self, arenas: PopulationArenas, b: int):
        self.arenas, self.b = arenas, b
        self.k = 0

    @property
    def world(self):
        return self.arenas.world

    @property
    def agents(self) -> Agents:
        return self.arenas.agents

    def _robot(self, slot: int) -> int:
        return self.b * self.arenas.config.n_agents + slot

    def start(self, config, seed, params, kinds, seeds, places) -> None:
        self.arenas._start(self.b, params, kinds, seeds, places)

    def step(self) -> np.ndarray:
        self.k += 1
        self.arenas.step_to(self.k)
        return self.arenas.poses[self._robot(0):self._robot(self.arenas.config.n_agents)]

    def collect(self):
        logs = self.arenas.logs[self.b]
        self.arenas.logs[self.b] = ([], [])
        return logs

    def replace(self, slot: int, kind: str, seed: int, place=None) -> None:
        robot = self._robot(slot)
        self.arenas.agents.replace(robot, kind, seed)
        self.arenas.da[robot] = 0.0         # the verdict judged before the newcomer came is not its own
        if place is not None:
            # (the observer is not reset: the spawn point is out of meeting range of every robot, and the jump
            # ends any interaction the robot was in)
            self.arenas.world.place(robot, place)

    def finish(self) -> NeuralState | None:
        agents = self.arenas.agents
        if agents.brain is None:
            return None
        rows = [r for r, i in enumerate(agents.learner_idx) if self._robot(0) <= i < self._robot(self.arenas.config.n_agents)]
        return agents.brain.state.select(rows) if rows else None


def in_process_rig(config, seed: int, world=None) -> ArenaRig:
    """A population alone in this process (a batch of one)."""
    return PopulationArenas(config, [seed], world).rigs[0]
