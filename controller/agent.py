"""Agents: brain (learners) or rules (experts) + proximity smoothing + action module.

One ``Agents`` object drives a batch of robots, each a learner (a CTRNN tag &
reward brain) or a rule-based expert ("R" or "L": random walk until something
is detected, then dance in its fixed direction; thesis §4.2.1). Per control
tick (thesis §4.1.2): read the IR, update the smoothed proximity, step the
brains (10 Euler steps) with the dopamine delivered, choose the behaviour and
turn it into wheel speeds (crash recovery first).
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from .behaviours import ActionModule, ActionParams
from .brain import Brain
from .kernels import BEHAVIOUR_L, BEHAVIOUR_NONE, BEHAVIOUR_R, EVENT_L, EVENT_NONE, EVENT_NULL, EVENT_R
from .network import Network, dancer_network
from .params import BrainParams
from .proximity import DEFAULT_THRESHOLD, ProximityFilter

KINDS = ("learner", "R", "L")
EVENT_LETTER = {EVENT_R: "R", EVENT_L: "L", EVENT_NULL: "N"}      # a response event as the logs write it


@njit(cache=True)
def _expert_tick(detected, engaged, expert_idx, expert_behaviour, behaviour, events):
    """Experts dance their direction while something is detected; an onset is a response event."""
    for m in range(expert_idx.shape[0]):
        i = expert_idx[m]
        if detected[i]:
            behaviour[i] = expert_behaviour[m]
            if not engaged[i]:
                events[i] = EVENT_R if expert_behaviour[m] == BEHAVIOUR_R else EVENT_L
        else:
            behaviour[i] = BEHAVIOUR_NONE
    for i in range(detected.shape[0]):
        engaged[i] = detected[i]


@njit(cache=True)
def _decouple(detected, detecting_ticks, blind_ticks, dance_max, release):
    """Blind robots detect nothing this tick; a robot that has detected something for dance_max ticks
    goes blind for release ticks (in place, on ``detected``)."""
    for i in range(detected.shape[0]):
        if blind_ticks[i] > 0:
            detected[i] = False
            blind_ticks[i] -= 1
        detecting_ticks[i] = detecting_ticks[i] + 1 if detected[i] else 0
        if detecting_ticks[i] >= dance_max:
            blind_ticks[i] = release
            detecting_ticks[i] = 0


@dataclass(frozen=True)
class Decoupling:
    """How an agent ends a dance on its own, without an arena reset (a population, docs/populations.md):
    after ``dance_max_s`` of continuous detection it ignores what it detects for ``release_s`` (its brain
    sees no stimulus, its behaviour is released) and walks on, still backing off from what it bumps into."""
    dance_max_s: float = 15.0
    release_s: float = 5.0
    tick_s: float = 0.1

    def __post_init__(self) -> None:
        for name in ("dance_max_s", "release_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0 and abs(value / self.tick_s - round(value / self.tick_s)) < 1e-6):
                raise ValueError(f"decoupling: {name} must be a positive whole number of {self.tick_s} s ticks, got {value!r}")

    @functools.cached_property
    def ticks(self) -> tuple[int, int]:
        return round(self.dance_max_s / self.tick_s), round(self.release_s / self.tick_s)


class Agents:
    def __init__(self, kinds, seeds, learning=True, network: Network | None = None,
                 brain_params: BrainParams | None = None, action_params: ActionParams = ActionParams(),
                 proximity_threshold: float = DEFAULT_THRESHOLD, decoupling: Decoupling | None = None):
        kinds = list(kinds)
        seeds = np.asarray(list(seeds), dtype=np.int64)
        if any(k not in KINDS for k in kinds):
            raise ValueError(f"agent kinds must be among {KINDS}, got {sorted(set(kinds) - set(KINDS))}")
        if len(seeds) != len(kinds):
            raise ValueError("one seed per agent")
        self.kinds = kinds
        self.n = len(kinds)
        self._index()
        self.brain = Brain(seeds=seeds[self.learner_idx], network=network, params=brain_params,
                           learning=learning) if len(self.learner_idx) else None
        self._network = self.brain.network if self.brain is not None else (network or dancer_network())
        self._brain_params, self._learning = brain_params, bool(np.all(learning))
        self.proximity = ProximityFilter(self.n, proximity_threshold)
        # the action module's random streams are distinct from the brains' (different key derivation)
        self.actions = ActionModule(self.n, seeds * 2 + 1, action_params)
        self.behaviour = np.zeros(self.n, dtype=np.int8)
        self._engaged = np.zeros(self.n, dtype=bool)
        self.events = np.zeros(self.n, dtype=np.int8)
        self.decoupling = decoupling
        self.detecting_ticks = np.zeros(self.n, dtype=np.int64)   # decoupling: ticks of continuous detection
        self.blind_ticks = np.zeros(self.n, dtype=np.int64)       # ... and ticks still ignoring what it detects

    def _index(self) -> None:
        kinds = self.kinds
        self.learner_idx = np.array([i for i, k in enumerate(kinds) if k == "learner"], dtype=np.int64)
        self.expert_idx = np.array([i for i, k in enumerate(kinds) if k != "learner"], dtype=np.int64)
        self.expert_behaviour = np.array([BEHAVIOUR_R if kinds[i] == "R" else BEHAVIOUR_L for i in self.expert_idx],
                                         dtype=np.int8)
        self._da = np.zeros(len(self.learner_idx))

    def tick(self, raw_ir, da=None) -> np.ndarray:
        """One control tick: (n, 8) raw IR, (n,) DA delivered now -> (n, 2) wheel speeds."""
        detected = self.proximity.update(raw_ir)
        if self.decoupling is not None:
            _decouple(detected, self.detecting_ticks, self.blind_ticks, *self.decoupling.ticks)
        self.detected = detected
        self.events[:] = EVENT_NONE
        if self.brain is not None:
            li = self.learner_idx
            if da is not None:
                self._da[:] = np.asarray(da, dtype=np.float64)[li]
            else:
                self._da[:] = 0.0
            self.events[li] = self.brain.tick(detected[li], self._da)
            self.behaviour[li] = self.brain.state.behaviour
        _expert_tick(detected, self._engaged, self.expert_idx, self.expert_behaviour, self.behaviour, self.events)
        return self.actions.command(raw_ir, self.behaviour)

    def replace(self, robot: int, kind: str, seed: int, state=None) -> None:
        """A new agent on robot ``robot`` (a population's newcomer): kind "learner" (a fresh brain of
        seed ``seed``, or ``state``, a one-agent NeuralState) or "R"/"L". The robot's body state is
        reset and its random walk drawn from the new seed: the robot then runs exactly what
        ``Agents([kind], [seed])`` would (a bus controller's ``configure``)."""
        from .brain import Brain, keys_from_seeds
        from .state import NeuralState

        if kind not in KINDS:
            raise ValueError(f"agent kinds must be among {KINDS}, got {kind!r}")
        old = self.kinds[robot]
        if kind == "learner" and state is None:
            network = self.brain.network if self.brain is not None else None
            state = NeuralState.fresh(network or self._network, keys_from_seeds([seed]))
        if old == "learner" and kind == "learner":
            self.brain.replace_agent(int(np.flatnonzero(self.learner_idx == robot)[0]), state)
        else:
            rows = {int(i): r for r, i in enumerate(self.learner_idx)}
            keep = [i for i in self.learner_idx if i != robot]
            self.kinds[robot] = kind
            learners = sorted(keep + ([robot] if kind == "learner" else []))
            if learners:
                parts = [state if i == robot else self.brain.state.select([rows[i]]) for i in learners]
                learning = [self._learning if i == robot else bool(self.brain.learning[rows[i]]) for i in learners]
                params = self.brain.params if self.brain is not None else self._brain_params
                self.brain = Brain(network=self._network, params=params, learning=learning,
                                   state=NeuralState.stack(parts))
            else:
                self.brain = None
            self._index()
        self._engaged[robot] = False
        self.behaviour[robot] = BEHAVIOUR_NONE
        self.actions.reseed(robot, 2 * int(seed) + 1)
        self.reset_body([robot])

    def reset_body(self, robots=None) -> None:
        """After a robot is moved (episode reset): clear sensor history and behaviour state, keep the brain."""
        self.proximity.reset(robots)
        self.actions.reset(robots)
        robots = slice(None) if robots is None else robots
        self.detecting_ticks[robots] = 0
        self.blind_ticks[robots] = 0


__all__ = ["Agents", "Decoupling", "KINDS", "EVENT_L", "EVENT_LETTER", "EVENT_NULL", "EVENT_R"]
