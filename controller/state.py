"""NeuralState: everything an agent's nervous system is, for a batch of agents.

A state can be snapshotted, restored, sliced to single agents, stacked into
batches and validated. Validation never touches a running brain: a Brain
validates a candidate state completely before copying it in.
"""
from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from .network import Network
from .params import BrainParams


class StateError(ValueError):
    """A neural state that is malformed or inconsistent with its network."""


# name -> (dtype, shape suffix in terms of N nodes); the leading axis is agents.
ARRAY_SPECS = {
    "y": (np.float64, ("N",)),          # node activations
    "w": (np.float64, ("N", "N")),      # weights, from -> to
    "w_init": (np.float64, ("N", "N")), # initial weights = lower magnitude bound
    "c": (np.float64, ("N", "N")),      # eligibility tags
    "d": (np.float64, ()),              # dopamine level
    "rng": (np.uint64, (2,)),           # noise generator (key, counter)
    "noise": (np.float64, ("N",)),      # current standard-normal noise value per node (OU state)
    "behaviour": (np.int8, ()),         # locked behaviour: 0 none, 1 R, 2 L
    "engaged": (np.bool_, ()),          # stimulus present at the last tick
    "ticks": (np.int64, ()),            # age in control ticks
}


@dataclass
class NeuralState:
    y: np.ndarray
    w: np.ndarray
    w_init: np.ndarray
    c: np.ndarray
    d: np.ndarray
    rng: np.ndarray
    noise: np.ndarray
    behaviour: np.ndarray
    engaged: np.ndarray
    ticks: np.ndarray

    @classmethod
    def fresh(cls, network: Network, keys: np.ndarray) -> "NeuralState":
        """Naive agents: initial weights, everything else at rest (y = 0)."""
        keys = np.asarray(keys, dtype=np.uint64)
        a, n = keys.shape[0], network.n_nodes
        rng = np.zeros((a, 2), dtype=np.uint64)
        rng[:, 0] = keys
        return cls(
            y=np.zeros((a, n)),
            w=np.repeat(network.initial_weights[None], a, axis=0),
            w_init=np.repeat(network.initial_weights[None], a, axis=0),
            c=np.zeros((a, n, n)),
            d=np.zeros(a),
            rng=rng,
            noise=np.zeros((a, n)),
            behaviour=np.zeros(a, dtype=np.int8),
            engaged=np.zeros(a, dtype=bool),
            ticks=np.zeros(a, dtype=np.int64),
        )

    @property
    def n_agents(self) -> int:
        return self.y.shape[0]

    def arrays(self) -> dict[str, np.ndarray]:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def copy(self) -> "NeuralState":
        return NeuralState(**{k: v.copy() for k, v in self.arrays().items()})

    def select(self, agents) -> "NeuralState":
        """The sub-batch of the given agent indices (a copy)."""
        idx = np.atleast_1d(np.asarray(agents, dtype=np.int64))
        return NeuralState(**{k: v[idx].copy() for k, v in self.arrays().items()})

    @staticmethod
    def stack(states: list["NeuralState"]) -> "NeuralState":
        if not states:
            raise StateError("cannot stack an empty list of states")
        return NeuralState(**{
            k: np.concatenate([getattr(s, k) for s in states]) for k in ARRAY_SPECS
        })

    def equals(self, other: "NeuralState") -> bool:
        """Bit-for-bit equality of every array."""
        return all(np.array_equal(v, getattr(other, k)) for k, v in self.arrays().items())


def validate(state: NeuralState, network: Network, params: BrainParams) -> None:
    """Raise StateError naming the first problem; return None if the state is sound."""
    arrays = state.arrays()
    if set(arrays) != set(ARRAY_SPECS):
        raise StateError(f"state arrays {sorted(arrays)} differ from {sorted(ARRAY_SPECS)}")
    n = network.n_nodes
    n_agents = None
    for name, (dtype, suffix) in ARRAY_SPECS.items():
        value = arrays[name]
        if not isinstance(value, np.ndarray):
            raise StateError(f"{name}: expected a numpy array, got {type(value).__name__}")
        if value.dtype != np.dtype(dtype):
            raise StateError(f"{name}: dtype {value.dtype}, expected {np.dtype(dtype)}")
        expected = tuple(n if dim == "N" else dim for dim in suffix)
        if value.ndim != 1 + len(expected) or value.shape[1:] != expected:
            raise StateError(f"{name}: shape {value.shape}, expected (agents, {', '.join(map(str, expected))})".replace(", )", ")"))
        if n_agents is None:
            n_agents = value.shape[0]
        elif value.shape[0] != n_agents:
            raise StateError(f"{name}: {value.shape[0]} agents, other arrays have {n_agents}")
        if value.dtype.kind == "f" and not np.all(np.isfinite(value)):
            raise StateError(f"{name}: contains NaN or infinite values")
    if n_agents == 0:
        raise StateError("state holds no agents")
    mask = network.mask
    w, w_init = state.w, state.w_init
    if np.any(w_init[:, ~mask] != 0) or np.any(w[:, ~mask] != 0):
        raise StateError(f"weights exist outside the topology of network {network.name!r}")
    if np.any(w_init[:, mask] == 0):
        raise StateError(f"w_init is zero on a connection of network {network.name!r}")
    if np.any(np.abs(w_init[:, mask]) > params.w_max):
        raise StateError(f"|w_init| exceeds w_max = {params.w_max}")
    if params.weight_rule == "signed":           # Eq. 4.6 on the value: within [w_init, w_max]
        if np.any(w[:, mask] < w_init[:, mask]) or np.any(w[:, mask] > params.w_max):
            raise StateError(f"a weight lies outside [w_init, w_max = {params.w_max}] (signed weight rule)")
    else:
        if np.any(np.sign(w[:, mask]) != np.sign(w_init[:, mask])):
            raise StateError("a weight has a different sign from its initial weight")
        mag, lo = np.abs(w[:, mask]), np.abs(w_init[:, mask])
        if np.any(mag < lo) or np.any(mag > params.w_max):
            raise StateError(f"a weight lies outside [|w_init|, w_max = {params.w_max}]")
    if np.any(state.c < 0) or np.any(state.c[:, ~mask] != 0):
        raise StateError("tags c must be >= 0 and zero outside the topology")
    if not np.all(np.isin(state.behaviour, (0, 1, 2))):
        raise StateError("behaviour codes must be 0 (none), 1 (R) or 2 (L)")
    if np.any(state.ticks < 0):
        raise StateError("ticks must be >= 0")
