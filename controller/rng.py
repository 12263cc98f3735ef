"""Counter-based random numbers for batches: each row has its own (key, counter).

Row k's stream is the SplitMix64 sequence mix64(key + i*golden), i = 1, 2, ...,
so a row's numbers depend only on its own key and counter, never on the batch
it is part of, and its whole generator state is two integers that serialise
exactly. Used for the brain's neural noise and the simulator's sensor noise.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_S30, _S27, _S31, _S11 = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(11)
_ONE, _TWO = np.uint64(1), np.uint64(2)
_TWO_POW_M53 = 1.0 / 9007199254740992.0


@njit(cache=True, inline="always")
def mix64(z):
    """SplitMix64 finaliser: a bijective 64-bit hash."""
    z = (z ^ (z >> _S30)) * _MIX1
    z = (z ^ (z >> _S27)) * _MIX2
    return z ^ (z >> _S31)


@njit(cache=True)
def gaussian(rng, a):
    """One standard normal from agent ``a``'s counter-based generator.

    ``rng[a] = (key, counter)``; value k of the stream is mix64(key + k*golden)
    (the SplitMix64 sequence), so an agent's noise depends only on its own key
    and counter, never on the batch it runs in. Box-Muller on two uniforms.
    """
    key = rng[a, 0]
    k = rng[a, 1]
    x1 = mix64(key + (k + _ONE) * _GOLDEN)
    x2 = mix64(key + (k + _TWO) * _GOLDEN)
    rng[a, 1] = k + _TWO
    u1 = (np.float64(x1 >> _S11) + 1.0) * _TWO_POW_M53     # (0, 1]
    u2 = np.float64(x2 >> _S11) * _TWO_POW_M53             # [0, 1)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


@njit(cache=True)
def seed_keys(seeds, out):
    """Generator keys from integer seeds (decorrelated by hashing)."""
    for a in range(seeds.shape[0]):
        out[a] = mix64(np.uint64(seeds[a]) * _GOLDEN + _ONE)


@njit(cache=True)
def fill_normals(rng, out):
    """out[k, :] <- standard normals from row k's generator, for every row k."""
    for k in range(out.shape[0]):
        for m in range(out.shape[1]):
            out[k, m] = gaussian(rng, k)


def new_state(seeds) -> np.ndarray:
    """A (rows, 2) uint64 generator state from non-negative integer seeds."""
    seeds = np.atleast_1d(np.asarray(seeds, dtype=np.int64))
    if np.any(seeds < 0):
        raise ValueError("seeds must be non-negative integers")
    state = np.zeros((seeds.shape[0], 2), dtype=np.uint64)
    keys = np.empty(seeds.shape[0], dtype=np.uint64)
    seed_keys(seeds.astype(np.uint64), keys)
    state[:, 0] = keys
    return state


@njit(cache=True)
def fill_uniforms(rng, out):
    """out[k, :] <- uniforms in [0, 1) from row k's generator, for every row k."""
    for k in range(out.shape[0]):
        key = rng[k, 0]
        for m in range(out.shape[1]):
            rng[k, 1] += _ONE
            out[k, m] = np.float64(mix64(key + rng[k, 1] * _GOLDEN) >> _S11) * _TWO_POW_M53
