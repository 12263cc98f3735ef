"""The brain's arithmetic: compiled, batched, pure functions over state arrays.

One call advances every agent of a batch by one control tick (thesis §4.1.2):

  A. inputs: stimulus current from proximity, fresh noise on hidden nodes, DA;
  B. ``steps_per_tick`` Euler steps of the CTRNN (Eq. 4.1), dopamine (Eq. 4.5),
     tags (Eqs. 4.3a/b, 4.4) and weights (Eq. 4.6);
  C. output control (Eqs. 4.2a/b) with the behaviour lock.

Arrays are shaped ``(agents, ...)``; a single agent is a batch of one, so one
code path serves a robot in real time and thousands of agents in a sweep.
The functions mutate the state arrays they are given and hold no state of
their own. Set NUMBA_DISABLE_JIT=1 to run them as plain Python (slow) for
debugging or coverage.
"""
from __future__ import annotations

import math

import numba
import numpy as np
from numba import njit

from .rng import gaussian

# Behaviour codes (state) and response-event codes (output of a tick).
BEHAVIOUR_NONE, BEHAVIOUR_R, BEHAVIOUR_L = 0, 1, 2
EVENT_NONE, EVENT_R, EVENT_L, EVENT_NULL = 0, 1, 2, 3

_TINY = 1e-200  # |d| and c below this are zero for every purpose (Δw = h·c·d)


@njit(cache=True, inline="always")
def sigmoid(x):
    return 1.0 / (1.0 + math.exp(-x))


@njit(cache=True)
def resting_activation(w, a, theta, iterations, out):
    """||y||: the fixed point of Eq. 4.1 with no stimulus and no noise.

    Solves y_i = sum_j w_ji sigma(y_j + theta) by fixed-point iteration from 0.
    """
    n = out.shape[0]
    for i in range(n):
        out[i] = 0.0
    s = np.empty(n)
    for _ in range(iterations):
        for j in range(n):
            s[j] = sigmoid(out[j] + theta)
        for i in range(n):
            acc = 0.0
            for j in range(n):
                acc += w[a, j, i] * s[j]
            out[i] = acc


@njit(cache=True, inline="always")
def dominates(ya, yb, theta_diff):
    """Eq. 4.2b, y_a / y_b > theta_diff, extended to y_b <= 0 (then: y_a > 0)."""
    if yb > 0.0:
        return ya > theta_diff * yb
    return ya > 0.0


@njit(cache=True)
def select_behaviour(yr, yl, rest_r, rest_l, theta_out, theta_diff):
    """Eqs. 4.2a/b: R, L or none from the output activations and their resting values."""
    if yr - rest_r > theta_out and dominates(yr, yl, theta_diff):
        return BEHAVIOUR_R
    if yl - rest_l > theta_out and dominates(yl, yr, theta_diff):
        return BEHAVIOUR_L
    return BEHAVIOUR_NONE


def named_constants(values: dict) -> np.ndarray:
    """A compiled kernel's constants, each under its name: a one-element numpy structured array (a record;
    a kernel reads ``consts[0].name``). Each field takes its value's dtype and shape, so numbers, flags
    and index arrays travel together, and a kernel reads every one by name: no order to match by hand.
    (A record array is also the cheapest argument for numba to dispatch on: one array.)"""
    dtype = np.dtype([(name, np.asarray(v).dtype, np.shape(v)) for name, v in values.items()])
    consts = np.zeros(1, dtype)
    for name, v in values.items():
        consts[name] = v
    # plain Python (NUMBA_DISABLE_JIT=1) reads fields as attributes of a recarray's records
    return consts.view(np.recarray) if numba.config.DISABLE_JIT else consts


def brain_constants(network, params) -> np.ndarray:
    """brain_tick's constants for a network (controller.network.Network) and BrainParams (named_constants)."""
    p = params
    return named_constants({
        "pre": network.edges[0],                        # each edge's presynaptic node
        "post": network.edges[1],                       # ... and postsynaptic node
        "noisy_nodes": np.flatnonzero(network.noisy_nodes).astype(np.int64),
        "input_node": network.input_node, "right_node": network.right_node, "left_node": network.left_node,
        "h": p.h, "tau": p.tau, "theta": p.theta, "input_current": p.input_current,
        "n_steps": p.steps_per_tick,                    # Euler steps per tick
        "noise_std": p.noise_std,
        "noise_measured": p.noise_measured,             # noise scaled by the signal each node receives ...
        "noise_initial_weights": p.noise_signal_weights == "initial",   # ... through its initial weights
        # Ornstein-Uhlenbeck noise: exp(-tick / correlation time); 0: white
        "noise_keep": math.exp(-p.tick_s / p.noise_correlation_s) if p.noise_correlation_s > 0 else 0.0,
        "dy_scale": p.dy_time_unit_s / p.h, "tau_c": p.tau_c, "tau_d": p.tau_d, "w_max": p.w_max,
        "da_impulse": p.da_shape == "impulse",         # d += DA at the tick, else DA held over the tick
        "inhibitory_plasticity": p.inhibitory_plasticity,
        "theta_out": p.theta_out, "theta_diff": p.theta_diff, "rest_iterations": p.rest_iterations,
        "noise_input": p.noise_reference == "input",    # noise against the input node's stimulus current
        "signed_weights": p.weight_rule == "signed",    # Eq. 4.6 on the signed value
        "freeze_excitatory": p.freeze_on == "excitatory",   # only a weight at +w_max stops the others growing
        "freeze_input": p.freeze_on == "input",             # only an input weight at w_max does (a diagnostic)
    })


@njit(cache=True)
def brain_tick(y, w, w_init, c, d, rng, noise, behaviour, engaged, proximity, da, learning, consts, ticks, events):
    """One control tick of every agent; ``consts``: the batch's constants (brain_constants)."""
    const = consts[0]
    n_agents, n = y.shape
    n_edges = const.pre.shape[0]
    k_y = const.h / const.tau
    s = np.empty(n)
    y_new = np.empty(n)
    dy = np.empty(n)
    inp = np.empty(n)
    rest = np.empty(n)
    for a in range(n_agents):
        # A. inputs for this tick
        for i in range(n):
            inp[i] = 0.0
        if proximity[a]:
            inp[const.input_node] = const.input_current
        if const.noise_measured:
            # SNR against the power of the signal each node receives at the start of the tick
            for j in range(n):
                s[j] = sigmoid(y[a, j] + const.theta)
        for m in range(const.noisy_nodes.shape[0]):
            i = const.noisy_nodes[m]
            # a fresh standard normal each tick, or an Ornstein-Uhlenbeck step (noise_keep = exp(-tick/corr))
            z = gaussian(rng, a)
            noise[a, i] = const.noise_keep * noise[a, i] + math.sqrt(1.0 - const.noise_keep * const.noise_keep) * z
            scale = const.noise_std
            if const.noise_measured:
                # the signal node i receives, through its initial weights (the noise does not grow with
                # learning; docs/model.md decision 1) or through its current ones
                acc = inp[i]
                if const.noise_initial_weights:
                    for j in range(n):
                        acc += w_init[a, j, i] * s[j]
                else:
                    for j in range(n):
                        acc += w[a, j, i] * s[j]
                scale = const.noise_std * abs(acc)
            elif const.noise_input:
                # against the stimulus current the input node receives now: no stimulus, no noise
                scale = const.noise_std * const.input_current if proximity[a] else 0.0
            inp[i] += scale * noise[a, i]
        da_held = da[a]
        if const.da_impulse:
            d[a] += da[a]
            da_held = 0.0
        learns = learning[a]

        # B. Euler steps
        for _ in range(const.n_steps):
            for j in range(n):
                s[j] = sigmoid(y[a, j] + const.theta)
            for i in range(n):
                acc = inp[i]
                for j in range(n):
                    acc += w[a, j, i] * s[j]
                y_new[i] = y[a, i] + k_y * (acc - y[a, i])            # Eq. 4.1
                dy[i] = (y_new[i] - y[a, i]) * const.dy_scale
            d[a] += const.h * (da_held - d[a] / const.tau_d)                # Eq. 4.5
            if abs(d[a]) < _TINY:     # flush: subnormal floats make every later step ~4x slower
                d[a] = 0.0
            frozen = False
            for e in range(n_edges):
                i, j = const.pre[e], const.post[e]
                ca = dy[i] * abs(dy[j]) * y_new[j]                    # Eq. 4.3a
                ca = math.atan(ca) if ca > 0.0 else 0.0               # Eq. 4.3b
                c[a, i, j] += const.h * (ca - c[a, i, j] / const.tau_c)     # Eq. 4.4
                if c[a, i, j] < _TINY:
                    c[a, i, j] = 0.0
                if (abs(w[a, i, j]) >= const.w_max and (w[a, i, j] > 0.0 or not const.freeze_excitatory)
                        and (i == const.input_node or not const.freeze_input)):
                    frozen = True
            if learns:
                for e in range(n_edges):                              # Eq. 4.6
                    i, j = const.pre[e], const.post[e]
                    if w_init[a, i, j] < 0.0 and not const.inhibitory_plasticity:
                        continue
                    dw = const.h * c[a, i, j] * d[a]    # change of the weight's magnitude
                    if dw > 0.0 and frozen:
                        continue
                    if const.signed_weights:          # Eq. 4.6 on the signed value, within [w_init, w_max]
                        value = w[a, i, j] + dw
                        w[a, i, j] = min(max(value, w_init[a, i, j]), const.w_max)
                        continue
                    lo = abs(w_init[a, i, j])
                    mag = abs(w[a, i, j]) + dw
                    if mag < lo:
                        mag = lo
                    elif mag > const.w_max:
                        mag = const.w_max
                    w[a, i, j] = mag if w_init[a, i, j] > 0.0 else -mag
            for i in range(n):
                y[a, i] = y_new[i]

        # C. output control with the behaviour lock
        events[a] = EVENT_NONE
        if proximity[a]:
            if behaviour[a] == BEHAVIOUR_NONE:
                resting_activation(w, a, const.theta, const.rest_iterations, rest)
                chosen = select_behaviour(y[a, const.right_node], y[a, const.left_node], rest[const.right_node],
                                          rest[const.left_node], const.theta_out, const.theta_diff)
                behaviour[a] = chosen
                events[a] = chosen       # EVENT_R == BEHAVIOUR_R, EVENT_L == BEHAVIOUR_L
        else:
            if engaged[a] and behaviour[a] == BEHAVIOUR_NONE:
                events[a] = EVENT_NULL
            behaviour[a] = BEHAVIOUR_NONE
        engaged[a] = proximity[a]
        ticks[a] += 1
