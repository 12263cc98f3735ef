"""Network topologies: which nodes exist, how they are wired, which are input/output.

Weights follow the thesis's naming: ``w[i, j]`` is the connection from node
``i`` to node ``j`` (w12 = node 1 -> node 2), zero-based in code (w12 is
``w[0, 1]``). A non-zero initial weight marks a connection that exists and
learns; its sign says whether it is excitatory or inhibitory.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

RESPONSES = ("N", "R", "L")  # behaviour codes 0, 1, 2


@dataclass(frozen=True)
class Network:
    name: str
    initial_weights: np.ndarray     # (nodes, nodes), from -> to
    input_node: int
    right_node: int                 # output node of the "R" behaviour
    left_node: int                  # output node of the "L" behaviour

    def __post_init__(self) -> None:
        w = np.asarray(self.initial_weights, dtype=np.float64)
        if w.ndim != 2 or w.shape[0] != w.shape[1]:
            raise ValueError(f"initial_weights must be square, got shape {w.shape}")
        n = w.shape[0]
        for label in ("input_node", "right_node", "left_node"):
            if not 0 <= getattr(self, label) < n:
                raise ValueError(f"{label} out of range for {n} nodes")
        w.setflags(write=False)
        object.__setattr__(self, "initial_weights", w)

    @property
    def n_nodes(self) -> int:
        return self.initial_weights.shape[0]

    @property
    def mask(self) -> np.ndarray:
        """Connections that exist (and learn)."""
        return self.initial_weights != 0

    @property
    def edges(self) -> tuple[np.ndarray, np.ndarray]:
        """(pre, post) index arrays of the existing connections, row-major."""
        pre, post = np.nonzero(self.mask)
        return pre.astype(np.int64), post.astype(np.int64)

    @property
    def noisy_nodes(self) -> np.ndarray:
        """Nodes that receive additive noise: all but the input and outputs (§4.1.1)."""
        noisy = np.ones(self.n_nodes, dtype=bool)
        noisy[[self.input_node, self.right_node, self.left_node]] = False
        return noisy

    def weight_name(self, pre: int, post: int) -> str:
        return f"w{pre + 1}{post + 1}" if self.n_nodes < 10 else f"w{pre + 1}_{post + 1}"

    def to_dict(self) -> dict:
        return {
            "name": self.name,
            "initial_weights": self.initial_weights.tolist(),
            "input_node": self.input_node,
            "right_node": self.right_node,
            "left_node": self.left_node,
        }

    @classmethod
    def from_dict(cls, data: dict) -> "Network":
        return cls(
            name=str(data["name"]),
            initial_weights=np.array(data["initial_weights"], dtype=np.float64),
            input_node=int(data["input_node"]),
            right_node=int(data["right_node"]),
            left_node=int(data["left_node"]),
        )


def dancer_network() -> Network:
    """The 5-node network of thesis Fig. 4.5.

    Node 1 input; nodes 2, 3 hidden with mutual inhibition; node 4 "Right",
    node 5 "Left". w12 = w13 = 2, w23 = w32 = -2, w24 = w35 = 5.
    """
    w = np.zeros((5, 5))
    w[0, 1] = w[0, 2] = 2.0
    w[1, 2] = w[2, 1] = -2.0
    w[1, 3] = w[2, 4] = 5.0
    return Network("dancer-5", w, input_node=0, right_node=3, left_node=4)
