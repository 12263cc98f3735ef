"""The log-likelihoods of bench/search_one_model.py: higher where our samples look like the thesis's figures."""
import importlib.util
import math
import sys
from pathlib import Path

import pytest

pytest.importorskip("scipy")
BENCH = Path(__file__).resolve().parents[1] / "bench"
sys.path.insert(0, str(BENCH))
spec = importlib.util.spec_from_file_location("search_one_model", BENCH / "search_one_model.py")
search = importlib.util.module_from_spec(spec)
sys.modules["search_one_model"] = search     # dataclasses look their module up while the class is made
spec.loader.exec_module(search)
from chains.observer import TaskParams  # noqa: E402


# the task of the one models before study v5: a dance judged over 0.6 s, a crash punished once
V4_TASK = TaskParams(repeat_dance_s=None, da_latch=True, dance_window_s=0.6, dance_bearing_deg=20.0,
                     dance_heading_deg=10.0)


def minutes(values):
    return [v * 60.0 for v in values]


def test_fig62_likelihood_prefers_the_thesis_spread():
    thesis_like = minutes([8 + 14 * k / 30 for k in range(30)] + [22 + 25 * k / 30 for k in range(30)])
    too_fast = minutes([5 + 10 * k / 60 for k in range(60)])
    assert search.ll_fig62(thesis_like, 60) > search.ll_fig62(too_fast, 60) + 20
    half_never = thesis_like[:30] + [None] * 30
    assert search.ll_fig62(thesis_like, 60) > search.ll_fig62(half_never, 60)


def test_fig63_likelihood_rewards_all_discovering_and_the_orderings():
    fast, slow = minutes([10 + k / 2 for k in range(20)]), minutes([30 + k / 2 for k in range(20)])
    slowest = minutes([40 + k / 2 for k in range(20)])
    ordered, parts = search.ll_fig63([fast, slow, slow, slowest], 20)
    assert parts["lower reward slower at DA_p -0.5"] == pytest.approx(math.log(401 / 401))
    assert parts["all found (1.0, -0.5)"] == pytest.approx(20 * math.log(20.5 / 21))
    reversed_, _ = search.ll_fig63([slowest, slow, slow, fast], 20)
    missing, _ = search.ll_fig63([fast, slow, slow, slowest[:10] + [None] * 10], 20)
    assert ordered > reversed_ and ordered > missing


def test_vat_and_pair_likelihoods():
    assert search.ll_vat(10, 10, [8.0] * 10) > search.ll_vat(5, 10, [8.0] * 10)
    assert search.ll_vat(10, 10, [8.0] * 10) > search.ll_vat(10, 10, [4.0] * 9 + [None])
    on_target = {m: [v - 0.01, v + 0.01] * 10 for m, v in search.THESIS_PAIRS.items()}
    off_target = {m: [v - 0.11, v - 0.09] * 10 for m, v in search.THESIS_PAIRS.items()}
    assert search.ll_pairs(on_target) > search.ll_pairs(off_target)


V2_READING = {"noise_reference": "signal", "snr_db_signal": 10.0, "dy_time_unit_s": 0.05, "reward": "latched",
              "da_delay_s": 0.0, "dance_window_s": 1.2, "crash": "until apart", "start_separation": 0.3}


def test_v2_space_fixes_the_magnitude_rule_and_builds_valid_constants():
    optuna = pytest.importorskip("optuna")
    overrides = search.suggest_v2(optuna.trial.FixedTrial(V2_READING))
    assert overrides["brain.weight_rule"] == "magnitude" and overrides["brain.noise_correlation_s"] == 0.0
    assert overrides["task.repeat_dance_s"] is None and overrides["task.da_latch"] is True
    assert overrides["task.dance_bearing_deg"] == pytest.approx(40.0)          # 20 deg scaled with the 1.2 s window
    assert overrides["task.repeat_crash_s"] == 0.1 and overrides["task.repeat_crash_until_apart"] is True
    _, brain, _ = search.build({k: v for k, v in overrides.items() if not k.startswith("pair.")})
    assert brain.noise_reference == "signal" and brain.snr_db == 10.0 and brain.dy_time_unit_s == 0.05
    config = search.pair_config(overrides, t_learn_s=60.0)
    assert config.task.da_latch and config.start_separation == 0.3


def _study_with(optuna, params, overrides, value=-40.0, constraint=0.5):
    source = optuna.create_study(study_name="source", direction="maximize")
    probe = optuna.create_study(direction="maximize")
    probe.enqueue_trial(params)
    trial = probe.ask()
    search.suggest_v1(trial) if "weight_rule" in params else search.suggest_v2(trial)
    source.add_trial(optuna.trial.create_trial(
        params=trial.params, distributions=trial.distributions, value=value,
        user_attrs={"overrides": overrides, "result": {"ll_total": value}},
        constraints={"crash decrease >= dance increase / 3": constraint}))
    return source


def test_copy_measured_keeps_value_and_constraints_and_refuses_other_readings():
    optuna = pytest.importorskip("optuna")
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    overrides = search.suggest_v2(optuna.trial.FixedTrial(V2_READING))
    source = _study_with(optuna, V2_READING, overrides)
    target = optuna.create_study(direction="maximize")
    search.copy_measured(target, source, {0}, search.suggest_v2)
    search.copy_measured(target, source, {0}, search.suggest_v2)           # a second call copies nothing again
    assert len(target.trials) == 1
    copied = target.trials[0]
    assert copied.value == -40.0 and copied.constraints == {"crash decrease >= dance increase / 3": 0.5}
    assert copied.user_attrs["copied_from"] == "source#0" and copied.params == V2_READING
    signed = {"noise_reference": "input", "snr_db": 20.0, "noise_correlation_s": 0.0, "dy_time_unit_s": 0.05,
              "weight_rule": "signed", "reward": "latched", "da_delay_s": 0.0, "dance_window_s": 0.6, "crash": "once",
              "start_separation": 0.25}
    probe = optuna.create_study(direction="maximize")
    probe.enqueue_trial(signed)
    v1_overrides = search.suggest_v1(probe.ask())
    with pytest.raises(ValueError, match="not a reading of this space"):
        search.copy_measured(optuna.create_study(direction="maximize"), _study_with(optuna, signed, v1_overrides),
                             {0}, search.suggest_v2)


def test_a_screened_trial_is_pruned_with_what_it_measured_and_ranked_infeasible(monkeypatch):
    optuna = pytest.importorskip("optuna")
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    vat = {"full": 2, "n": 10, "t_wmax_min": [3.0] * 10, "median_t_wmax_min": 3.0}

    def screened(overrides, scale, screen, sizes=None):
        assert screen == search.Screen()
        raise search.Screened("vat 2/10 at 100 %", {"vat": vat})

    monkeypatch.setattr(search, "evaluate", screened)
    study = optuna.create_study(direction="maximize")
    study.enqueue_trial(V2_READING)
    study.optimize(lambda t: search.objective(t, 1.0, search.suggest_v2, search.Screen()), n_trials=1)
    trial = study.trials[0]
    assert trial.state == optuna.trial.TrialState.PRUNED
    assert trial.user_attrs["screened"] == "vat 2/10 at 100 %" and trial.user_attrs["partial"]["vat"]["full"] == 2
    assert trial.intermediate_values[0] == pytest.approx(search.ll_vat(2, 10, [3.0] * 10))
    assert all(v > 0 for v in trial.constraints.values()) and len(trial.constraints) == 2
    assert "screened: vat 2/10" in search.table(study)


def test_v3_space_keeps_the_thesis_10_db_and_starts_from_the_first_one_model():
    optuna = pytest.importorskip("optuna")
    overrides = search.suggest_v3(optuna.trial.FixedTrial(search.V3_START))
    assert overrides["brain.snr_db"] == 10.0 and overrides["brain.noise_reference"] == "signal"
    _, brain, _ = search.build({k: v for k, v in overrides.items() if not k.startswith("pair.")})
    config = search.pair_config(overrides, t_learn_s=60.0)
    from controller.params import BrainParams
    # the first one model: the freeze on any weight, noise through the initial weights, T_dy 40 ms, the robots
    # 0.25 m apart, a dance judged over 0.6 s and a crash punished once
    assert brain == BrainParams(freeze_on="any", noise_signal_weights="initial", dy_time_unit_s=0.04)
    assert config.task == V4_TASK and config.start_separation == 0.25


def test_the_one_model_is_a_reading_of_v5_and_the_one_before_it_of_v4():
    optuna = pytest.importorskip("optuna")
    overrides = search.suggest_v5(optuna.trial.FixedTrial(search.ONE_MODEL))
    _, brain, _ = search.build({k: v for k, v in overrides.items() if not k.startswith("pair.")})
    config = search.pair_config(overrides, t_learn_s=60.0)
    from chains.pair import PAIR_TASK, PairConfig
    from controller.params import BrainParams
    assert brain == BrainParams() and brain.noise_signal_weights == "current" and config.task == PAIR_TASK
    assert config.start_separation == PairConfig().start_separation
    before = search.suggest_v4(optuna.trial.FixedTrial(search.V4_ONE_MODEL))
    _, brain, _ = search.build({k: v for k, v in before.items() if not k.startswith("pair.")})
    assert brain == BrainParams(noise_signal_weights="initial", dy_time_unit_s=0.0325)
    assert search.pair_config(before, t_learn_s=60.0).task == V4_TASK
    fixed = search.suggest_v3(optuna.trial.FixedTrial({**search.V3_START, "noise_reference": "fixed",
                                                       "noise_reference_power": 2.0}))
    assert fixed["brain.snr_db"] == 10.0 and fixed["brain.noise_reference_power"] == 2.0


def test_v5_starts_from_the_one_model_of_v4_and_then_its_noise_through_the_current_weights():
    optuna = pytest.importorskip("optuna")
    brains, tasks = [], []
    for reading in search.V5_START:
        overrides = search.suggest_v5(optuna.trial.FixedTrial(reading))
        _, brain, _ = search.build({k: v for k, v in overrides.items() if not k.startswith("pair.")})
        config = search.pair_config(overrides, t_learn_s=60.0)
        assert config.start_separation == 0.385
        brains.append(brain)
        tasks.append(config.task)
    assert brains[0].noise_signal_weights == "initial" and brains[1].noise_signal_weights == "current"
    assert brains[1] == brains[0].replace(noise_signal_weights="current") and tasks[0] == tasks[1] == V4_TASK
    assert search.SPACE_SIZES["v5"]["emergence"] == 60


def test_v6_starts_from_the_one_model_and_keeps_the_current_weights_noise():
    optuna = pytest.importorskip("optuna")
    start = {k: search.ONE_MODEL[k] for k in ("dy_time_unit_s", "dance_window_s", "start_separation")}
    overrides = search.suggest_v6(optuna.trial.FixedTrial(start))
    assert search.pinned(overrides) == overrides == search.pinned(search.suggest_v5(optuna.trial.FixedTrial(search.ONE_MODEL)))
    _, brain, _ = search.build({k: v for k, v in overrides.items() if not k.startswith("pair.")})
    from controller.params import BrainParams
    assert brain == BrainParams()
    far = search.suggest_v6(optuna.trial.FixedTrial({**start, "dance_window_s": 1.2}))
    assert far["task.dance_bearing_deg"] == pytest.approx(40.0) and far["brain.noise_signal_weights"] == "current"
    assert search.SPACE_SIZES["v6"] == {"emergence": 60, "pairs": 50}


def test_spaces_before_v9_name_the_action_module_they_ran_under():
    optuna = pytest.importorskip("optuna")
    from controller.behaviours import ActionParams
    assert search.build(search.ACTION_BEFORE_V9)[2] == ActionParams()          # today's defaults
    start = {k: search.ONE_MODEL[k] for k in ("dy_time_unit_s", "dance_window_s", "start_separation")}
    for overrides in (search.suggest_v6(optuna.trial.FixedTrial(start)), search.suggest_v8(optuna.trial.FixedTrial(start)),
                      search.suggest_v5(optuna.trial.FixedTrial(search.ONE_MODEL))):
        assert {k: overrides[k] for k in search.ACTION_BEFORE_V9} == search.ACTION_BEFORE_V9
        journaled = {k: v for k, v in overrides.items() if not k.startswith("action.")}   # as v1-v8 wrote them
        assert search.pinned(journaled) == search.pinned(overrides) == overrides
    v9 = search.suggest_v9(optuna.trial.FixedTrial({**start, "dance_orbit_radius": 0.12, "dance_speed": 0.045,
                                                    "recovery_s": 0.4, "recovery_speed": 0.054}))
    assert v9["action.recovery_s"] == 0.4 and v9["action.dance_orbit_radius"] == 0.12 and search.pinned(v9) == v9


def test_confirmation_seed_sets_are_disjoint_from_each_other_and_from_the_search_and_reported_seeds():
    spec = importlib.util.spec_from_file_location("confirm_one_model", BENCH / "confirm_one_model.py")
    confirm = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(confirm)
    sizes = {**confirm.CONFIRM_SIZES, "chains": 10}

    def used(seeds):
        return {s for part, first in seeds.items() for s in range(first, first + sizes[part])}

    first, second = used(confirm.confirm_seeds()), used(confirm.confirm_seeds(80_000))
    search_seeds = used({part: first for part, first in search.SEEDS.items()})
    assert confirm.confirm_seeds() == confirm.CONFIRM_SEEDS
    assert not first & second and not (first | second) & search_seeds and min(first | second) >= 5000
    lines = [{"trial": 3, "seed_base": b, "result": {"ll_total_with_chains": v, "meets_mechanism": True}}
             for b, v in ((70_000, -30.0), (80_000, -40.0))]
    assert confirm.mean_objective({line["seed_base"]: line["result"] for line in lines}) == -35.0
