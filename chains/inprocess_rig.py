"""The in-process rig: a batch of arenas of a backend in this process (the simulator by default),
the agents as one batch, the reward observer on the backend's true poses."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from controller.agent import EVENT_LETTER, Agents

from .observer import OUTCOME_CRASH, OUTCOME_DANCE, RewardObserver
from .rig import RIG_OPTIONS, TICK_S, EpisodeLog, Layout



class Delivery:
    """What the brains receive, tick by tick, of the DA the observer delivers (PairConfig.da_delay_s): every
    value arrives da_delay_s after it was sent, across resets too (the brain does not know the robots were
    moved). By default it passes the DA through unchanged. (DA latched is the observer's: TaskParams.da_latch.)
    """

    def __init__(self, n_pairs: int, config):
        self.line = np.zeros((round(config.da_delay_s / TICK_S), n_pairs))   # a ring of the last sent values
        self.head = 0

    def __call__(self, da: np.ndarray) -> np.ndarray:
        if len(self.line):
            sent, da = da, self.line[self.head].copy()
            self.line[self.head] = sent
            self.head = (self.head + 1) % len(self.line)
        return da


class InProcessRig:
    """``world``: any backend with two robots per run, ``place`` and true poses (default: a simulator
    made for each batch, chains.pair.make_world); ``record``: (run, episode) to record tick by tick."""
    name = "the in-process simulation"
    options = frozenset(RIG_OPTIONS)

    def __init__(self, world=None, record=()):
        self._world = world
        self.record = list(record)
        self.recordings = []

    def capacity(self, n_runs: int) -> int:
        return n_runs

    def start(self, layout: Layout, config, params, initial_state, label: str = "") -> None:
        from .pair import make_world, start_poses

        n = layout.n_runs
        self.config, self.n = config, n
        self.world = self._world if self._world is not None else make_world(layout.seeds, config)
        self.agents = Agents(layout.kinds, layout.agent_seeds, learning=config.learning, brain_params=params,
                             action_params=config.action)
        if initial_state is not None:
            self.agents.brain.restore(initial_state)
        self.brain_robots = layout.brain_robots
        self.observer = RewardObserver(n, config.task, TICK_S)
        self.poses = start_poses(config)
        self.da_robots = np.zeros(2 * n)           # delivered with the next tick, across resets too
        self.delivery = Delivery(n, config)
        self.punish_ticks = round(config.crash_stall_s / TICK_S)
        self.stalled = np.zeros(n, dtype=bool)
        self.stall_ticks = np.zeros(n, dtype=np.int64)
        self._recorded = {key: EpisodeRecording(*key) for key in self.record}

    def _reset(self) -> None:
        self.stalled[:] = False
        self.stall_ticks[:] = 0
        for k in range(self.n):
            for j, pose in enumerate(self.poses):
                self.world.place(2 * k + j, pose)
        self.agents.reset_body()
        self.observer.reset()
        self.world.stop()

    def episode(self, episode: int, first_tick: int, n_ticks: int, advance) -> EpisodeLog:
        self._reset()
        world, agents, n = self.world, self.agents, self.n
        log = EpisodeLog.empty(n)
        met = np.zeros(n, dtype=bool)
        recordings = [(k, self._recorded[(k, episode)]) for k in range(n) if (k, episode) in self._recorded]
        for tick in range(first_tick, first_tick + n_ticks):
            raw = world.read_proximity()
            wheels = agents.tick(raw, self.da_robots)
            if self.punish_ticks:
                wheels = np.where(np.repeat(self.stalled, 2)[:, None], 0.0, wheels)
            world.set_wheel_speeds(wheels)
            world.advance(TICK_S)
            t = round((tick + 1) * TICK_S, 6)
            events = agents.events
            for i in np.flatnonzero(events):
                log.responses[i].append((t, EVENT_LETTER[int(events[i])]))
            judged = self.observer.update(t, world.poses().reshape(n, 2, 3))
            outcome, interacting, judged_da = judged.outcome, judged.interacting, judged.da   # each read builds a view
            sent = judged.robot_da[:, 0]                    # both robots of an arena are sent the same DA
            da = self.delivery(self._stall(outcome, sent, t, log) if self.punish_ticks else sent)
            for k in np.flatnonzero(interacting & ~met):
                log.meetings[k].append(t)
            met |= interacting
            self.da_robots = np.repeat(da, 2)
            if recordings:
                _record_tick(recordings, t, world.poses(), raw, agents.behaviour, outcome)
            for k in np.flatnonzero(outcome):
                kind = "dance" if outcome[k] == OUTCOME_DANCE else "crash" if outcome[k] == OUTCOME_CRASH else "?"
                log.outcomes[k].append((t, kind, float(judged_da[k])))
            advance(1)
        if agents.brain is not None:
            w = agents.brain.state.w
            for row, robot in enumerate(self.brain_robots):
                log.weights[robot] = w[row].copy()
        return log

    def _stall(self, outcome, judged_da, t, log) -> np.ndarray:
        """The crash-stall probe (PairConfig.crash_stall_s): a judged crash stalls the pair until the reset and is
        punished again every tick for the first crash_stall_s of the stall."""
        held = self.stalled & (outcome != OUTCOME_CRASH) & (self.stall_ticks < self.punish_ticks)
        da = np.where(held, self.config.task.da_punish, judged_da)
        self.stall_ticks[self.stalled] += 1
        self.stalled |= outcome == OUTCOME_CRASH
        for k in np.flatnonzero(held):
            log.outcomes[k].append((t, "stall", float(da[k])))
        return da

    def finish(self):
        self.recordings += [self._recorded[key] for key in self.record]
        return self.agents.brain.snapshot() if self.agents.brain is not None else None


@dataclass
class EpisodeRecording:
    """What one arena did during one episode, tick by tick (for rendering)."""
    run: int
    episode: int
    t: list = field(default_factory=list)
    poses: list = field(default_factory=list)       # (2, 3) per tick
    ir: list = field(default_factory=list)          # (2, 8) raw per tick
    behaviour: list = field(default_factory=list)   # (2,) codes per tick
    outcome: list = field(default_factory=list)     # observer outcome per tick


def _record_tick(recordings, t, poses, raw, behaviour, outcome) -> None:
    for k, rec in recordings:
        rec.t.append(t)
        rec.poses.append(poses[2 * k: 2 * k + 2].copy())
        rec.ir.append(raw[2 * k: 2 * k + 2].copy())
        rec.behaviour.append(behaviour[2 * k: 2 * k + 2].copy())
        rec.outcome.append(int(outcome[k]))
