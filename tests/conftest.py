import numpy as np
import pytest

from controller.brain import Brain
from controller.params import BrainParams

QUIET = BrainParams(snr_db=float("inf"))  # noise off: exact arithmetic


@pytest.fixture
def quiet_brain():
    def make(n=1, **changes):
        return Brain(seeds=range(n), params=QUIET.replace(**changes))
    return make


def run_ticks(brain, n, proximity=False, da=None):
    prox = np.full(brain.n_agents, proximity)
    for _ in range(n):
        brain.tick(prox, da)
