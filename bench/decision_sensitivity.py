"""How much does a small weight asymmetry decide a response, and how does that change as weights grow?

    python bench/decision_sensitivity.py --agents 2000

Non-learning brains with hand-set weights get meeting-like stimuli (proximity on for 3 s, then off
for 2 s so the response lock is released, five times). For input weights w12 = s(1 + a), w13 = s,
inhibitory weights w23 = w32 = -max(2, 0.8 s) and output weights 5 (about what two naive
learners grow together, docs/reproduction.md), it prints the share of R among the responses and the
null rate, for the pair experiment's brain (`PAIR_BRAIN`, fixed noise sigma 0.1) and the vat's
(`BrainParams()`, noise 10 dB below each node's input).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from chains.pair import PAIR_BRAIN  # noqa: E402
from controller.brain import Brain, keys_from_seeds  # noqa: E402
from controller.kernels import EVENT_L, EVENT_NULL, EVENT_R  # noqa: E402
from controller.network import dancer_network  # noqa: E402
from controller.params import BrainParams  # noqa: E402
from controller.state import NeuralState  # noqa: E402


def responses(params: BrainParams, scale: float, asym: float, n: int, meetings: int = 5) -> tuple[float, float]:
    network = dancer_network()
    state = NeuralState.fresh(network, keys_from_seeds(range(n)))
    w = state.w
    w[:, 0, 1], w[:, 0, 2] = scale * (1 + asym), scale
    w[:, 1, 2] = w[:, 2, 1] = -max(2.0, 0.8 * scale)
    brain = Brain(network=network, params=params, learning=False, state=state)
    on, off = np.ones(n, dtype=bool), np.zeros(n, dtype=bool)
    counts = {EVENT_R: 0, EVENT_L: 0, EVENT_NULL: 0}
    for _ in range(meetings):
        for proximity, ticks in ((on, 30), (off, 20)):
            for _ in range(ticks):
                events = brain.tick(proximity)
                for e in counts:
                    counts[e] += int(np.count_nonzero(events == e))
    given = counts[EVENT_R] + counts[EVENT_L]
    return counts[EVENT_R] / max(given, 1), counts[EVENT_NULL] / max(given + counts[EVENT_NULL], 1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--agents", type=int, default=2000)
    args = parser.parse_args()
    asyms = [0.0, 0.01, 0.02, 0.05, 0.10]
    print("| brain | input weight s | " + " | ".join(f"P(R), w12 = w13 + {a:.0%}" for a in asyms)
          + " | null rate (a = 0) |")
    print("|---" * (3 + len(asyms)) + "|")
    for name, params in (("pair (fixed sigma 0.1)", PAIR_BRAIN), ("vat (10 dB, signal)", BrainParams())):
        for scale in (2.0, 3.5, 5.0):
            cells = [responses(params, scale, a, args.agents) for a in asyms]
            print(f"| {name} | {scale:g} | " + " | ".join(f"{p:.2f}" for p, _ in cells) + f" | {cells[0][1]:.2f} |",
                  flush=True)


if __name__ == "__main__":
    main()
