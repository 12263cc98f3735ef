"""The brain's equations (thesis §4.1) against values computed by hand."""
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controller.brain import Brain
from controller.kernels import (BEHAVIOUR_L, BEHAVIOUR_NONE, BEHAVIOUR_R, EVENT_L, EVENT_NONE, EVENT_NULL,
                                select_behaviour)
from controller.network import dancer_network
from tests.conftest import QUIET, run_ticks


def sig(x):
    return 1.0 / (1.0 + math.exp(-x))


def test_one_euler_step_matches_hand_computation(quiet_brain):
    brain = quiet_brain(steps_per_tick=1)
    s = brain.state
    y0 = np.array([0.0, 0.5, 0.2, 0.1, 0.05])
    s.y[0] = y0
    brain.tick(np.array([True]))
    w = dancer_network().initial_weights
    p = QUIET
    sg = [sig(v + p.theta) for v in y0]
    inputs = [10.0, 0, 0, 0, 0]
    expected = [y0[i] + p.h / p.tau * (-y0[i] + sum(w[j, i] * sg[j] for j in range(5)) + inputs[i]) for i in range(5)]
    np.testing.assert_allclose(s.y[0], expected, rtol=0, atol=1e-12)
    # y1 = 0 + 0.1 * 10 = 1 exactly: node 1 has no incoming connection
    assert s.y[0, 0] == pytest.approx(1.0, abs=1e-12)
    # tags after one step: c = h * arctan+(dy_i |dy_j| y_j), dy in units of dy_time_unit_s
    scale = p.dy_time_unit_s / p.h
    dy = (np.array(expected) - y0) * scale
    for i, j in zip(*dancer_network().edges):
        x = dy[i] * abs(dy[j]) * expected[j]
        ca = math.atan(x) if x > 0 else 0.0
        assert s.c[0, i, j] == pytest.approx(p.h * ca, abs=1e-15), (i, j)


def test_tag_decays_by_1_over_e_in_tau_c_without_coactivation(quiet_brain):
    brain = quiet_brain()
    run_ticks(brain, 100)                      # settle at rest: dy = 0, hence CA = 0
    brain.state.c[0, 0, 1] = 1.0
    ticks = round(QUIET.tau_c / QUIET.tick_s)  # 2 s
    run_ticks(brain, ticks)
    steps = ticks * QUIET.steps_per_tick
    assert brain.state.c[0, 0, 1] == pytest.approx((1 - QUIET.h / QUIET.tau_c) ** steps, rel=1e-9)
    assert brain.state.c[0, 0, 1] == pytest.approx(math.exp(-1), rel=3e-3)


def test_dopamine_decays_by_1_over_e_in_tau_d(quiet_brain):
    brain = quiet_brain()
    brain.learning[:] = False
    brain.state.d[0] = 1.0
    run_ticks(brain, 2)                        # 20 steps = 0.2 s = tau_d
    assert brain.state.d[0] == pytest.approx((1 - QUIET.h / QUIET.tau_d) ** 20, rel=1e-12)
    assert brain.state.d[0] == pytest.approx(math.exp(-1), rel=0.03)


def test_impulse_delivery_raises_d_by_da(quiet_brain):
    brain = quiet_brain(steps_per_tick=1)
    brain.learning[:] = False
    brain.tick(np.array([False]), np.array([1.0]))
    assert brain.state.d[0] == pytest.approx(1.0 * (1 - QUIET.h / QUIET.tau_d))


def test_reward_raises_only_tagged_weights(quiet_brain):
    brain = quiet_brain(steps_per_tick=1)
    run_ticks(brain, 100)
    s = brain.state
    s.c[0] = 0.0
    s.c[0, 0, 1] = 2.0                         # only w12 tagged
    s.d[0] = 1.0
    w_before = s.w.copy()
    brain.tick(np.array([False]))
    changed = np.argwhere(s.w[0] != w_before[0])
    assert changed.tolist() == [[0, 1]]
    assert s.w[0, 0, 1] > w_before[0, 0, 1]


def test_punishment_lowers_only_tagged_weights(quiet_brain):
    brain = quiet_brain(steps_per_tick=1)
    run_ticks(brain, 100)
    s = brain.state
    s.w[0, 0, 1] = s.w[0, 0, 2] = 6.0          # room to decrease above w_init = 2
    s.c[0] = 0.0
    s.c[0, 0, 2] = 1.0                         # only w13 tagged
    s.d[0] = -0.5
    brain.tick(np.array([False]))
    assert s.w[0, 0, 2] < 6.0
    assert s.w[0, 0, 1] == 6.0


def test_inhibitory_weights_are_reinforced_in_magnitude(quiet_brain):
    brain = quiet_brain(steps_per_tick=1)
    run_ticks(brain, 100)
    s = brain.state
    s.c[0] = 0.0
    s.c[0, 1, 2] = 1.0                         # w23 = -2
    s.d[0] = 1.0
    brain.tick(np.array([False]))
    assert s.w[0, 1, 2] < -2.0


def test_freeze_blocks_every_increase_while_a_weight_sits_at_w_max(quiet_brain):
    brain = quiet_brain(steps_per_tick=1)
    run_ticks(brain, 100)
    s = brain.state
    s.w[0, 0, 1] = QUIET.w_max
    s.w[0, 0, 2] = 4.0
    s.c[0] = 0.0
    s.c[0, 0, 2] = 1.0
    s.d[0] = 1.0
    brain.tick(np.array([False]))
    assert s.w[0, 0, 2] == 4.0                 # frozen: no increase
    s.d[0] = -1.0
    brain.tick(np.array([False]))
    assert s.w[0, 0, 2] < 4.0                  # decreases still happen
    s.w[0, 0, 1] = 9.0                         # nothing at w_max any more
    s.d[0] = 1.0
    w13 = s.w[0, 0, 2]
    brain.tick(np.array([False]))
    assert s.w[0, 0, 2] > w13




@pytest.mark.parametrize("freeze_on, frozen", [("any", True), ("excitatory", False)])
def test_an_inhibitory_weight_at_w_max_freezes_only_under_the_any_reading(quiet_brain, freeze_on, frozen):
    # §4.1.1: "while any of the weights hold this maximum value": |w23| = w_max freezes the others under "any";
    # under "excitatory" only a weight holding +w_max does, and w23 itself stays clipped at -w_max
    brain = quiet_brain(steps_per_tick=1, freeze_on=freeze_on)
    run_ticks(brain, 100)
    s = brain.state
    s.w[0, 1, 2] = -QUIET.w_max
    s.w[0, 0, 2] = 4.0
    s.c[0] = 0.0
    s.c[0, 0, 2] = s.c[0, 1, 2] = 1.0
    s.d[0] = 1.0
    brain.tick(np.array([False]))
    assert (s.w[0, 0, 2] == 4.0) == frozen
    assert s.w[0, 1, 2] == -QUIET.w_max
    s.w[0, 0, 1] = QUIET.w_max                 # an excitatory weight at w_max freezes under both readings
    w13 = s.w[0, 0, 2]
    brain.tick(np.array([False]))
    assert s.w[0, 0, 2] == w13


def test_under_the_input_diagnostic_only_an_input_weight_at_w_max_freezes(quiet_brain):
    # freeze_on="input" (a diagnostic, docs/model.md decision 2): an output weight at +w_max no longer stops the
    # others increasing; an input weight at w_max still does
    brain = quiet_brain(steps_per_tick=1, freeze_on="input")
    run_ticks(brain, 100)
    s = brain.state
    s.w[0, 1, 3] = QUIET.w_max                 # w24, an output weight
    s.w[0, 0, 2] = 4.0
    s.c[0] = 0.0
    s.c[0, 0, 2] = 1.0
    s.d[0] = 1.0
    brain.tick(np.array([False]))
    assert s.w[0, 0, 2] > 4.0
    s.w[0, 0, 1] = QUIET.w_max                 # w12, an input weight
    w13 = s.w[0, 0, 2]
    brain.tick(np.array([False]))
    assert s.w[0, 0, 2] == w13
@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**31),
    start=st.lists(st.floats(0, 1), min_size=6, max_size=6),
    tags=st.lists(st.floats(0, 50), min_size=6, max_size=6),
    da=st.lists(st.floats(-20, 20), min_size=8, max_size=8),
    prox=st.lists(st.booleans(), min_size=8, max_size=8),
)
def test_weights_never_leave_their_bounds(seed, start, tags, da, prox):
    brain = Brain(seeds=[seed])
    s = brain.state
    net = brain.network
    lo = np.abs(net.initial_weights)
    for k, (i, j) in enumerate(zip(*net.edges)):
        mag = lo[i, j] + start[k] * (brain.params.w_max - lo[i, j])
        s.w[0, i, j] = np.sign(net.initial_weights[i, j]) * mag
        s.c[0, i, j] = tags[k]
    for value, p in zip(da, prox):
        brain.tick(np.array([p]), np.array([value]))
        mag = np.abs(s.w[0][net.mask])
        assert np.all(mag >= lo[net.mask]) and np.all(mag <= brain.params.w_max)
        assert np.all(np.sign(s.w[0][net.mask]) == np.sign(net.initial_weights[net.mask]))
        assert np.all(s.w[0][~net.mask] == 0)


@pytest.mark.parametrize("yr, yl, expected", [
    (0.50, 0.10, BEHAVIOUR_R),    # above threshold, dominant
    (0.10, 0.50, BEHAVIOUR_L),
    (0.39, 0.01, BEHAVIOUR_NONE), # 0.39 - 0.1 = 0.29 < theta_out
    (0.41, 0.01, BEHAVIOUR_R),    # 0.31 > theta_out
    (0.50, 0.46, BEHAVIOUR_NONE), # ratio 1.087 < theta_diff
    (0.50, 0.45, BEHAVIOUR_R),    # ratio 1.111 > theta_diff
    (0.50, -0.2, BEHAVIOUR_R),    # y_b <= 0: y_a dominates
    (0.50, 0.50, BEHAVIOUR_NONE),
])
def test_output_control_thresholds(yr, yl, expected):
    assert select_behaviour(yr, yl, 0.1, 0.1, 0.3, 1.1) == expected


def test_behaviour_locked_while_stimulus_lasts_then_released(quiet_brain):
    brain = quiet_brain()
    s = brain.state
    s.behaviour[0] = BEHAVIOUR_R
    s.engaged[0] = True
    s.w[0, 0, 2] = 10.0                       # network now strongly favours L
    events = [int(brain.tick(np.array([True]))[0]) for _ in range(10)]
    assert events == [EVENT_NONE] * 10 and s.behaviour[0] == BEHAVIOUR_R
    assert brain.tick(np.array([False]))[0] == EVENT_NONE   # a response was given: no null event
    assert s.behaviour[0] == BEHAVIOUR_NONE
    events = [int(brain.tick(np.array([True]))[0]) for _ in range(10)]
    assert EVENT_L in events and s.behaviour[0] == BEHAVIOUR_L


def test_null_event_when_a_stimulus_ends_without_response(quiet_brain):
    brain = quiet_brain()
    brain.state.engaged[0] = True             # stimulated last tick, nothing selected
    assert brain.tick(np.array([False]))[0] == EVENT_NULL


def test_no_behaviour_without_stimulus():
    brain = Brain(seeds=range(50))
    for _ in range(300):
        events = brain.tick(np.zeros(50, bool))
        assert np.all((events == EVENT_NONE) | (events == EVENT_NULL))
    assert np.all(brain.state.behaviour == BEHAVIOUR_NONE)


def test_resting_activation_is_the_noise_free_fixed_point(quiet_brain):
    from controller.kernels import resting_activation
    brain = quiet_brain()
    run_ticks(brain, 200)
    out = np.empty(5)
    resting_activation(brain.state.w, 0, QUIET.theta, QUIET.rest_iterations, out)
    np.testing.assert_allclose(out, brain.state.y[0], atol=1e-9)
