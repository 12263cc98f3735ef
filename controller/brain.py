"""Brain: a thin stateful shell around the batched kernel in kernels.py."""
from __future__ import annotations

import numpy as np

from . import state_io
from . import rng
from .kernels import brain_constants, brain_tick
from .network import Network, dancer_network
from .params import BrainParams
from .state import NeuralState, StateError, validate


def keys_from_seeds(seeds) -> np.ndarray:
    return rng.new_state(seeds)[:, 0].copy()


class Brain:
    """A batch of CTRNN "tag & reward" brains sharing one network and parameter set.

    ``tick(proximity, da)`` advances every agent by one control tick
    (``params.steps_per_tick`` Euler steps) and returns response events
    (kernels.EVENT_*), one per agent.
    """

    def __init__(self, seeds=(0,), network: Network | None = None, params: BrainParams | None = None,
                 learning=True, state: NeuralState | None = None):
        self.network = network or dancer_network()
        self.params = params or BrainParams()
        if state is None:
            state = NeuralState.fresh(self.network, keys_from_seeds(seeds))
        else:
            validate(state, self.network, self.params)
            state = state.copy()
        self.state = state
        self.learning = np.broadcast_to(np.asarray(learning, dtype=np.bool_), (state.n_agents,)).copy()
        self._events = np.zeros(state.n_agents, dtype=np.int8)
        self._zero_da = np.zeros(state.n_agents)
        self._consts = brain_constants(self.network, self.params)

    @property
    def n_agents(self) -> int:
        return self.state.n_agents

    def tick(self, proximity, da=None) -> np.ndarray:
        s = self.state
        proximity = np.asarray(proximity, dtype=np.bool_)
        da = self._zero_da if da is None else np.asarray(da, dtype=np.float64)
        if proximity.shape != self._events.shape or da.shape != self._events.shape:
            raise ValueError(f"proximity and da must have shape ({s.n_agents},)")
        brain_tick(s.y, s.w, s.w_init, s.c, s.d, s.rng, s.noise, s.behaviour, s.engaged,
                   proximity, da, self.learning, self._consts, s.ticks, self._events)
        return self._events

    # ---- state ---------------------------------------------------------------
    def snapshot(self) -> NeuralState:
        return self.state.copy()

    def restore(self, state: NeuralState) -> None:
        """Replace the whole batch's state; a rejected state changes nothing."""
        validate(state, self.network, self.params)
        if state.n_agents != self.n_agents:
            raise StateError(f"state holds {state.n_agents} agents, this brain {self.n_agents}")
        for name, value in state.arrays().items():
            getattr(self.state, name)[...] = value

    def replace_agent(self, index: int, state: NeuralState) -> None:
        """Overwrite one agent (virtual agent replacement); a rejected state changes nothing."""
        validate(state, self.network, self.params)
        if state.n_agents != 1:
            raise StateError(f"replace_agent takes a one-agent state, got {state.n_agents}")
        for name, value in state.arrays().items():
            getattr(self.state, name)[index] = value[0]

    def to_bytes(self, agents=None, meta: dict | None = None) -> bytes:
        state = self.state if agents is None else self.state.select(agents)
        return state_io.to_bytes(state, self.network, self.params, meta)

    def save(self, path, agents=None, meta: dict | None = None) -> None:
        state_io.atomic_write_bytes(path, self.to_bytes(agents, meta))

    @classmethod
    def load(cls, path, learning=True) -> "Brain":
        state, network, params, _ = state_io.load(path)
        return cls(network=network, params=params, learning=learning, state=state)

    def _compatible_state(self, data: bytes, source: str) -> NeuralState:
        state, network, params, _ = state_io.from_bytes(data, source)
        if network.to_dict() != self.network.to_dict():
            raise StateError(f"{source}: network {network.name!r} differs from this brain's {self.network.name!r}")
        if params != self.params:
            raise StateError(f"{source}: brain parameters differ from this brain's")
        return state

    def load_state(self, data: bytes, source: str = "<bytes>") -> None:
        """Restore from a payload made by another brain with this network and parameters."""
        self.restore(self._compatible_state(data, source))

    def replace_agent_from_bytes(self, index: int, data: bytes, source: str = "<bytes>") -> None:
        """Virtual agent replacement from a one-agent payload; a rejected payload changes nothing."""
        self.replace_agent(index, self._compatible_state(data, source))
