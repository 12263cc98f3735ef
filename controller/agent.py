"""Agents: brain (learners) or rules (experts) + proximity smoothing + action module.

One ``Agents`` object drives a batch of robots, each a learner (a CTRNN tag &
reward brain) or a rule-based expert ("R" or "L": random walk until something
is detected, then dance in its fixed direction; thesis §4.2.1). Per control
tick (thesis §4.1.2): read the IR, update the smoothed proximity, step the
brains (10 Euler steps) with the dopamine delivered, choose the behaviour and
turn it into wheel speeds (crash recovery first).
"""
from __future__ import annotations

import numpy as np
from numba import njit

from .behaviours import ActionModule, ActionParams
from .brain import Brain
from .kernels import BEHAVIOUR_L, BEHAVIOUR_NONE, BEHAVIOUR_R, EVENT_L, EVENT_NONE, EVENT_NULL, EVENT_R
from .network import Network
from .params import BrainParams
from .proximity import DEFAULT_THRESHOLD, ProximityFilter

KINDS = ("learner", "R", "L")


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


class Agents:
    def __init__(self, kinds, seeds, learning=True, network: Network | None = None,
                 brain_params: BrainParams | None = None, action_params: ActionParams = ActionParams(),
                 proximity_threshold: float = DEFAULT_THRESHOLD):
        kinds = list(kinds)
        seeds = np.asarray(list(seeds), dtype=np.int64)
        if any(k not in KINDS for k in kinds):
            raise ValueError(f"agent kinds must be among {KINDS}, got {sorted(set(kinds) - set(KINDS))}")
        if len(seeds) != len(kinds):
            raise ValueError("one seed per agent")
        self.kinds = kinds
        self.n = len(kinds)
        self.learner_idx = np.array([i for i, k in enumerate(kinds) if k == "learner"], dtype=np.int64)
        self.expert_idx = np.array([i for i, k in enumerate(kinds) if k != "learner"], dtype=np.int64)
        self.expert_behaviour = np.array([BEHAVIOUR_R if kinds[i] == "R" else BEHAVIOUR_L for i in self.expert_idx],
                                         dtype=np.int8)
        self.brain = Brain(seeds=seeds[self.learner_idx], network=network, params=brain_params,
                           learning=learning) if len(self.learner_idx) else None
        self.proximity = ProximityFilter(self.n, proximity_threshold)
        # the action module's random streams are distinct from the brains' (different key derivation)
        self.actions = ActionModule(self.n, seeds * 2 + 1, action_params)
        self.behaviour = np.zeros(self.n, dtype=np.int8)
        self._engaged = np.zeros(self.n, dtype=bool)
        self.events = np.zeros(self.n, dtype=np.int8)
        self._da = np.zeros(len(self.learner_idx))

    def tick(self, raw_ir, da=None) -> np.ndarray:
        """One control tick: (n, 8) raw IR, (n,) DA delivered now -> (n, 2) wheel speeds."""
        detected = self.proximity.update(raw_ir)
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

    def reset_body(self, robots=None) -> None:
        """After a robot is moved (episode reset): clear sensor history and behaviour state, keep the brain."""
        self.proximity.reset(robots)
        self.actions.reset(robots)


__all__ = ["Agents", "KINDS", "EVENT_L", "EVENT_NULL", "EVENT_R"]
