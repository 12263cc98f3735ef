"""Readings of the model the thesis allows, as options off by default (docs/model.md, "Readings the thesis
allows"): reward delivery (latched, delayed), crash punishment until the robots part, noise against the
stimulus current, the signed weight rule."""
import dataclasses

import numpy as np
import pytest

from chains.observer import OUTCOME_CRASH, RewardObserver, TaskParams, centre_distance
from chains.bus_pairs import BusRig
from chains.lab_pairs import LabRig
from chains.pair import PAIR_BRAIN, PAIR_TASK, PairConfig, Delivery, run_pairs
from controller.brain import Brain
from controller.params import BrainParams
from tests.conftest import QUIET
from tests.test_observer import TICK, events, head_on, run


def test_delivery_passes_da_through_by_default():
    delivery = Delivery(2, PairConfig())
    da = np.array([1.0, -0.5])
    assert np.array_equal(delivery(da), da)


def test_latched_da_is_held_until_the_interaction_ends_or_is_reset():
    """The crash is judged once; latched, both robots are sent its DA every tick until the robots part."""
    seq = head_on()                                    # contact, stalled, backing off at 4.5 s
    params = TaskParams(da_latch=True)
    obs = RewardObserver(1, params, TICK)
    times = np.arange(len(seq)) * TICK
    judged = [obs.update(t, p[None]) for t, p in zip(times, seq)]
    crash = [k for k, j in enumerate(judged) if j.outcome[0] == OUTCOME_CRASH]
    assert len(crash) == 1                             # judged once, as without the latch
    inside = np.array([j.interacting[0] for j in judged])
    sent = np.array([j.robot_da[0] for j in judged])   # (T, 2)
    end = crash[0] + int(np.argmin(inside[crash[0]:]))  # the first tick after the interaction
    assert end > crash[0] + 10
    assert (sent[crash[0]:end] == params.da_punish).all() and (sent[:crash[0]] == 0).all() and (sent[end:] == 0).all()
    unlatched = RewardObserver(1, TaskParams(), TICK)
    sent_once = np.array([unlatched.update(t, p[None]).robot_da[0] for t, p in zip(times, seq)])
    assert (sent_once != 0).any(axis=1).sum() == 1     # without the latch: the crash tick only
    obs.reset()
    for t, p in zip(times[:crash[0] + 3] + times[-1] + TICK, seq[:crash[0] + 3]):
        last = obs.update(t, p[None])
    assert last.robot_da[0, 0] == params.da_punish     # a reset forgets the held value: judged anew, then held
    obs.reset()
    assert obs.update(times[-1] * 3, seq[crash[0] + 1][None]).robot_da[0, 0] == 0


def test_delayed_da_arrives_the_delay_later_across_resets():
    delivery = Delivery(1, PairConfig(da_delay_s=0.3))
    seen = [float(delivery(np.array([da]))[0]) for da in [1.0, 0, -0.5, 0, 0, 0, 0]]
    assert seen == [0, 0, 0, 1.0, 0, -0.5, 0]


def test_delay_must_be_whole_ticks_and_the_readings_are_in_process_only():
    with pytest.raises(ValueError, match="da_delay_s"):
        PairConfig(da_delay_s=0.25)
    for rig in (BusRig(stack=None), LabRig(stack=None)):
        for changes in ({"da_delay_s": 3.0}, {"crash_stall_s": 1.0}):
            with pytest.raises(ValueError, match="in-process"):
                run_pairs([3], ["R"], PairConfig(t_learn_s=1.0, **changes), rig=rig)


def test_a_delay_changes_the_run_and_no_option_changes_the_default():
    config = PairConfig(t_learn_s=60.0)
    base, _ = run_pairs([3], ["R"], config)
    same, _ = run_pairs([3], ["R"], dataclasses.replace(config, da_delay_s=0.0))
    late, _ = run_pairs([3], ["R"], dataclasses.replace(config, da_delay_s=3.0))
    assert np.array_equal(base[0].final_weights, same[0].final_weights)
    assert not np.array_equal(base[0].final_weights, late[0].final_weights)
    assert base[0].meetings and base[0].meetings[0][0] == 0


def test_crash_punished_until_the_robots_part():
    seq = head_on()                                   # stalled in contact, backing off at 4.5 s
    params = TaskParams(repeat_crash_s=0.1, repeat_crash_until_apart=True)
    ev = events(*run(seq, params=params))
    assert all(e[1] == OUTCOME_CRASH for e in ev)
    contact_only = events(*run(seq, params=TaskParams(repeat_crash_s=0.1)))
    distance = centre_distance(seq)
    first = round(ev[0][0] / TICK)
    apart = first + int(np.argmax(distance[first:] > params.leave_distance))   # the interaction ends
    assert [round(e[0] / TICK) for e in ev] == list(range(first, apart))
    assert len(ev) > len(contact_only)


def test_noise_against_the_stimulus_current_is_zero_without_a_stimulus():
    def trace(params, stimulus):
        brain = Brain(seeds=[5], params=params, learning=False)
        ys = []
        for _ in range(30):
            brain.tick(np.array([stimulus]))
            ys.append(brain.state.y[0].copy())
        return np.array(ys)

    noisy = BrainParams(noise_reference="input")
    assert noisy.noise_std == pytest.approx(10 ** -0.5)
    assert np.array_equal(trace(noisy, False), trace(QUIET, False))
    assert not np.array_equal(trace(noisy, True), trace(QUIET, True))
    with pytest.raises(ValueError, match="noise_reference"):
        BrainParams(noise_reference="other")


@pytest.mark.parametrize("rule, sign", [("magnitude", -1), ("signed", +1)])
def test_reward_moves_an_inhibitory_weight_by_the_rule(rule, sign):
    """A tagged inhibitory w23 = -2 under reward: more inhibitory by magnitude, towards 0 when signed."""
    brain = Brain(seeds=[0], params=QUIET.replace(weight_rule=rule))
    brain.state.c[0, 1, 2] = 1.0
    brain.tick(np.array([False]), np.array([1.0]))
    assert np.sign(brain.state.w[0, 1, 2] - (-2.0)) == sign
    assert brain.state.w[0, 0, 1] == 2.0               # untagged: unchanged
    snapshot = brain.snapshot()
    brain.restore(snapshot)                            # the state passes validation under its own rule


def test_signed_rule_is_validated_on_values():
    from controller.state import StateError, validate
    brain = Brain(seeds=[0], params=QUIET.replace(weight_rule="signed"))
    state = brain.snapshot()
    state.w[0, 1, 2] = 1.0                              # w23 crossed to excitation: allowed when signed
    validate(state, brain.network, brain.params)
    with pytest.raises(StateError, match="different sign"):
        validate(state, brain.network, QUIET)
    state.w[0, 1, 2] = -3.0                             # below w_init: not allowed when signed
    with pytest.raises(StateError, match="signed"):
        validate(state, brain.network, brain.params)


def test_one_brain_and_the_readings_of_the_one_model():
    """One brain for every experiment (the defaults); the pairs' task latches DA, the other readings are off."""
    assert PAIR_BRAIN == BrainParams()
    assert PAIR_BRAIN.weight_rule == "magnitude" and PAIR_BRAIN.noise_reference == "signal"
    assert PAIR_TASK.da_latch and PAIR_TASK.repeat_dance_s is None and PAIR_TASK.repeat_crash_s is None
    assert PairConfig().da_delay_s == 0 and PairConfig().crash_stall_s == 0
    assert not TaskParams().repeat_crash_until_apart and not TaskParams().da_latch
