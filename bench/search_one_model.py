"""One constant set for the vat, pairs and emergence: an Optuna search over the readings the thesis allows.

    pip install -e ".[search]"
    nice -n 10 python bench/search_one_model.py --trials 20            # continues the study in --journal
    nice -n 10 python bench/search_one_model.py --trials 500 --stop-file STOP   # until the file STOP appears
    python bench/search_one_model.py --trials 0 --table                 # the trials so far, as markdown
    nice -n 19 python bench/search_one_model.py --space v2 --trials 10  # the narrowed space (study one-model-v2)

Each trial draws one reading of every open choice (noise reference and level, dy unit, weight rule, reward
once / every tick / latched, delay, dance window, crash punishment, start separation; docs/model.md,
"Readings the thesis allows") and scores the log-likelihood of the thesis's published figures at the
thesis's own sample sizes, on the search seeds below (never the reported seed sets of docs/reproduction.md):

- vat (§4.1.3, Fig. 4.8): P(at least 9 of 10 runs at 100 % rewarded responses in the last minute), binomial on
  our share, times P(the thesis's one example run reaches w_max within 6.5-9.5 min, "around t = 8 m");
- isolated pairs (Fig. 4.13, 50 runs per learning time): the thesis's mean success at 5/7/10/12 min under the
  normal law of a 50-run mean of ours;
- Fig. 6.2 (60 pairs): the multinomial probability of the thesis's counts in [0, 8), [8, 22), [22, 47], (47, 60]
  min and "never" (0, 30, 30, 0, 0) under our discovery-time distribution (add-half smoothing);
- Fig. 6.3 (20 pairs per condition): P(20/20 discover within the hour) in each condition, and the probability
  that a 20-pair sample of ours shows each of the thesis's orderings (lower reward slower; stronger punishment
  slower), by resampling;
- the mechanism of §6.1.2 as Optuna constraints (chains/diagnose.py on the naive pairs): crash decrease at
  least a third of the dance increase, weight ratio in [0.8, 1.25] more than half the pre-discovery time.

The chain terms (Fig. 5.4's failed chains: search_one_model.ll_chains) cost about two trials; v3's and v4's
objectives have them, v1's and v2's do not. The study lives in a text journal (JSON lines) so later sessions
continue it.

Nine spaces, one study each in the same journal: "v1" (study "one-model", every reading), "v2" (study
"one-model-v2", narrowed by v1's 35 trials: suggest_v2), "v3" (study "one-model-v3": v2 at the thesis's 10 dB,
with Fig. 5.4's chain terms in the objective, from the first one model), "v4" (study "one-model-v4": v3 with
the freeze on an excitatory weight only; its trial 71 was the second one model), "v5" (study "one-model-v5":
around trial 71, the noise measured through the initial or the current weights, 60 naive pairs a trial; its trial
35, confirmed by bench/confirm_one_model.py, is the one model), "v6" (study "one-model-v6": around v5's
trial 35, 50 isolated pairs and 60 naive pairs a trial), "v7" (study "one-model-v7": v6 with Chapter 6's rate
window open, 10 responses or 20 episodes), "v8" (study "one-model-v8": v7 with the 20-episode window) and "v9"
(study "one-model-v9": v6 with the action module's dance and crash recovery open). v1-v3
keep the freeze on any weight and v1-v4 the noise through the initial weights, the readings they were measured under. v2 starts from v1's trials 0 and 1,
copied with their measurements; v2-v9 screen: the vat and the hardest Fig. 6.3 condition (0.5, -1) run first, and a
trial far off either (Screen) is pruned with what it measured. `--chains TRIALS` adds the chain terms to chosen
trials of a study afterwards.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from pathlib import Path

import numpy as np
from scipy import stats

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from calibrate_emergence import CONDITIONS, THESIS_PAIRS, build, pair_config  # noqa: E402
from calibrate_pair import success_at  # noqa: E402
from chains.chain import run_chains  # noqa: E402
from chains.diagnose import pair_mechanism, summarise_mechanism  # noqa: E402
from chains.metrics import fail_rate_by_generation  # noqa: E402
from chains.thesis_values import THESIS_FAILED_BY_9  # noqa: E402
from chains.emergence import DEFAULT_RATES, RATES, run_emergence  # noqa: E402
from chains.metrics import response_rates  # noqa: E402
from chains.pair import run_pairs  # noqa: E402
from chains.vat import VatConfig, run_vat  # noqa: E402

# Search seeds, disjoint from every seed set reported in docs/reproduction.md (0-4999).
SEEDS = {"vat": 60_000, "pairs": 61_000, "emergence": 62_000, "conditions": 63_000, "chains": 64_000}
FIG62_EDGES_MIN = (8.0, 22.0, 47.0, 60.0)
FIG62_COUNTS = (0, 30, 30, 0, 0)          # thesis Fig. 6.2: first ~8, median 22, last ~47 min, 60/60
THESIS_N = {"vat": 10, "pairs": 50, "fig63": 20}
VAT_WMAX_MIN = (6.5, 9.5)                 # §4.1.3: the first weight reaches w_max "around t = 8 m"
BASE_WINDOW = (0.6, 20.0, 10.0)           # the dance window (s) and bearing / heading thresholds (deg) spaces scale from


# readings journaled before BrainParams.freeze_on existed ran under its first default, the freeze on any weight;
# v1-v3 keep it (their trials measure the same again whatever the defaults become)
FREEZE_BEFORE_V4 = {"brain.freeze_on": "any"}
# v1-v4 measured the noise's signal through the initial weights (the default then), and keep that reading
NOISE_BEFORE_V5 = {"brain.noise_signal_weights": "initial"}


# v1-v8 ran under the action module's defaults of the time (ActionParams()), and keep them whatever they become
ACTION_BEFORE_V9 = {"action.dance_speed": 0.05, "action.dance_orbit_radius": 0.10, "action.recovery_s": 0.8,
                    "action.recovery_speed": 0.05}


def pinned(overrides: dict) -> dict:
    """Overrides with the freeze, noise and action readings of the time filled in where they do not name them."""
    return {**FREEZE_BEFORE_V4, **NOISE_BEFORE_V5, **ACTION_BEFORE_V9, **overrides}


def trial_overrides(trial) -> dict:
    """A journaled trial's overrides, with the freeze and noise readings it was measured under."""
    return pinned(trial.user_attrs["overrides"])


def suggest_v1(trial) -> dict:
    """One reading of every open choice, as "group.field" overrides of the experiments' constants (study
    "one-model", the first 35 trials)."""
    o = {**FREEZE_BEFORE_V4, **NOISE_BEFORE_V5}
    ref = trial.suggest_categorical("noise_reference", ["fixed", "signal", "input"])
    o["brain.noise_reference"] = ref
    if ref == "fixed":
        # 0 dBW is MATLAB awgn's literal reference (power 1); PAIR_BRAIN is 0.1
        o["brain.noise_reference_power"] = trial.suggest_float("noise_reference_power", 0.03, 1.0, log=True)
    o["brain.snr_db"] = trial.suggest_float("snr_db", 5.0, 25.0)
    o["brain.noise_correlation_s"] = trial.suggest_categorical("noise_correlation_s", [0.0, 0.5, 1.0])
    o["brain.dy_time_unit_s"] = trial.suggest_float("dy_time_unit_s", 0.02, 0.07)
    o["brain.weight_rule"] = trial.suggest_categorical("weight_rule", ["magnitude", "signed"])
    reward = trial.suggest_categorical("reward", ["once", "every 0.1 s", "every 0.2 s", "latched"])
    o["task.repeat_dance_s"] = {"once": None, "every 0.1 s": 0.1, "every 0.2 s": 0.2, "latched": None}[reward]
    o["task.da_latch"] = reward == "latched"
    o["pair.da_delay_s"] = trial.suggest_categorical("da_delay_s", [0.0, 1.0, 3.0])
    return _suggest_window_crash_start(trial, o, max_window_s=3.0, max_separation_m=0.6)


def suggest_v2(trial) -> dict:
    """The space narrowed by the first 35 trials (docs/reproduction.md, "Why the vat fails"; study "one-model-v2").

    Fixed: the magnitude weight rule (under the signed rule the vat's inhibitory weights w23, w32 are rewarded from
    -2 to about +5, the hidden nodes excite each other and the vat gives null responses: 0/10 at 100 %), white
    noise (no OU correlation), no 3 s delay (a dance's reward runs into the next episode), no once-per-interaction
    or every-0.2 s reward (nothing discovers). Noise levels are drawn where the vat can still reach 100 %: fixed
    power at the thesis's 10 dB, the input-referenced SNR from 18 dB (sigma 1.26) up."""
    o = {**FREEZE_BEFORE_V4, **NOISE_BEFORE_V5, "brain.weight_rule": "magnitude", "brain.noise_correlation_s": 0.0}
    ref = trial.suggest_categorical("noise_reference", ["fixed", "signal", "input"])
    o["brain.noise_reference"] = ref
    if ref == "fixed":
        o["brain.snr_db"] = 10.0
        o["brain.noise_reference_power"] = trial.suggest_float("noise_reference_power", 0.05, 3.0, log=True)
    elif ref == "signal":
        o["brain.snr_db"] = trial.suggest_float("snr_db_signal", 5.0, 20.0)
    else:
        o["brain.snr_db"] = trial.suggest_float("snr_db_input", 18.0, 35.0)
    return _suggest_v2_rest(trial, o)


def _suggest_v2_rest(trial, o: dict, max_window_s: float = 2.0, max_separation_m: float = 0.5) -> dict:
    """What v2, v3 and v4 draw beyond the noise: the dy unit, the reward (every tick or latched), its delay, and
    the window, crash and start."""
    o["brain.dy_time_unit_s"] = trial.suggest_float("dy_time_unit_s", 0.02, 0.06)
    reward = trial.suggest_categorical("reward", ["every 0.1 s", "latched"])
    o["task.repeat_dance_s"] = 0.1 if reward == "every 0.1 s" else None
    o["task.da_latch"] = reward == "latched"
    o["pair.da_delay_s"] = trial.suggest_categorical("da_delay_s", [0.0, 1.0])
    return _suggest_window_crash_start(trial, o, max_window_s, max_separation_m)


def _suggest_window_crash_start(trial, o: dict, max_window_s: float, max_separation_m: float,
                                min_separation_m: float = 0.25) -> dict:
    """The dance window (its thresholds scaled with it), the crash punishment and the start separation."""
    window = trial.suggest_float("dance_window_s", 0.6, max_window_s, step=0.2)
    o["task.dance_window_s"] = window
    o["task.dance_bearing_deg"] = BASE_WINDOW[1] * window / BASE_WINDOW[0]
    o["task.dance_heading_deg"] = BASE_WINDOW[2] * window / BASE_WINDOW[0]
    crash = trial.suggest_categorical("crash", ["once", "while touching", "until apart"])
    o["task.repeat_crash_s"] = None if crash == "once" else 0.1
    o["task.repeat_crash_until_apart"] = crash == "until apart"
    o["pair.start_separation"] = trial.suggest_float("start_separation", min_separation_m, max_separation_m)
    return {**ACTION_BEFORE_V9, **o}


def _suggest_10db(trial, freeze_on: str, max_window_s: float, max_separation_m: float) -> dict:
    """v3's and v4's reading: the thesis's SNR of 10 dB against a fixed power or each node's input signal, then
    _suggest_v2_rest."""
    o = {**NOISE_BEFORE_V5, "brain.freeze_on": freeze_on, "brain.weight_rule": "magnitude",
         "brain.noise_correlation_s": 0.0, "brain.snr_db": 10.0}
    ref = trial.suggest_categorical("noise_reference", ["fixed", "signal"])
    o["brain.noise_reference"] = ref
    if ref == "fixed":
        o["brain.noise_reference_power"] = trial.suggest_float("noise_reference_power", 0.05, 5.0, log=True)
    return _suggest_v2_rest(trial, o, max_window_s, max_separation_m)


def suggest_v3(trial) -> dict:
    """v2 with the thesis's SNR of 10 dB kept (§4.1.1: "SNR = 10dB"): what is open is the reference the SNR is
    measured against, a fixed power (MATLAB awgn's 0 dBW is 1) or each node's input signal; the objective adds
    Fig. 5.4's chain terms (study "one-model-v3"; docs/model.md, "One model")."""
    return _suggest_10db(trial, FREEZE_BEFORE_V4["brain.freeze_on"], max_window_s=2.0, max_separation_m=0.5)


def suggest_v4(trial) -> dict:
    """v3 with the freeze of §4.1.1 read literally: only a weight holding the maximum value w_max (an excitatory
    one at +10) stops the others increasing; an inhibitory weight is clipped at -w_max but does not freeze the
    network (the thesis's examples reach w_max on a pathway weight: w12 at 8 min, w13 at 11, w_L "after around 20
    minutes"; study "one-model-v4"; docs/model.md, decision 4). Start separation up to 0.6 m and dance windows up
    to 3 s (the readings that slow a naive pair's first meetings and dances)."""
    return _suggest_10db(trial, "excitatory", max_window_s=3.0, max_separation_m=0.6)


def suggest_v5(trial) -> dict:
    """Around v4's trial 71 (study "one-model-v5"): the freeze on an excitatory weight, noise 10 dB below each
    hidden node's input signal, DA latched and no delay fixed; open are the weights the signal is measured
    through (the initial ones, or the current ones: "SNR = 10dB via the external node input I_i", §4.1.1, names
    no weights; decision 1), T_dy 24-40 ms, the dance window 0.6-1.6 s, the crash and the start 0.28-0.45 m.
    (Under the latch the three crash readings deliver the same DA -- the held -0.5 until the robots part -- and
    learn the same, bit for bit: the crash parameter only changes how often the outcome log records the crash.)
    Each trial runs 60 naive pairs for Fig. 6.2 (SPACE_SIZES), v4's largest and noisiest term at 40."""
    o = {**ACTION_BEFORE_V9, "brain.freeze_on": "excitatory", "brain.weight_rule": "magnitude",
         "brain.noise_correlation_s": 0.0,
         "brain.snr_db": 10.0, "brain.noise_reference": "signal",
         "brain.noise_signal_weights": trial.suggest_categorical("noise_weights", ["initial", "current"]),
         "brain.dy_time_unit_s": trial.suggest_float("dy_time_unit_s", 0.024, 0.040),
         "task.repeat_dance_s": None, "task.da_latch": True, "pair.da_delay_s": 0.0}
    return _suggest_window_crash_start(trial, o, max_window_s=1.6, max_separation_m=0.45, min_separation_m=0.28)


def suggest_v6(trial) -> dict:
    """Around the one model (v5's trial 35; study "one-model-v6"): v5 with the noise through the current weights
    and the crash "once" fixed (under the latch every crash reading is the same model), T_dy 26-38 ms, the dance
    window 0.6-1.2 s and the start 0.30-0.42 m open. Each trial runs 50 isolated pairs (SPACE_SIZES; the pairs
    term moved most between v5's search and its held-out table) and 60 naive pairs."""
    return _around_the_one_model(trial, trial.suggest_float("dy_time_unit_s", 0.026, 0.038))


def _around_the_one_model(trial, dy_time_unit_s: float) -> dict:
    """The one model's readings at this T_dy, with the dance window (0.6-1.2 s) and the start (0.30-0.42 m) open."""
    o = {**ACTION_BEFORE_V9, "brain.freeze_on": "excitatory", "brain.weight_rule": "magnitude",
         "brain.noise_correlation_s": 0.0,
         "brain.snr_db": 10.0, "brain.noise_reference": "signal", "brain.noise_signal_weights": "current",
         "brain.dy_time_unit_s": dy_time_unit_s,
         "task.repeat_dance_s": None, "task.da_latch": True, "pair.da_delay_s": 0.0,
         "task.repeat_crash_s": None, "task.repeat_crash_until_apart": False}
    window = trial.suggest_float("dance_window_s", 0.6, 1.2, step=0.2)
    o["task.dance_window_s"] = window
    o["task.dance_bearing_deg"] = BASE_WINDOW[1] * window / BASE_WINDOW[0]
    o["task.dance_heading_deg"] = BASE_WINDOW[2] * window / BASE_WINDOW[0]
    o["pair.start_separation"] = trial.suggest_float("start_separation", 0.30, 0.42)
    return o


def suggest_v7(trial) -> dict:
    """v6's space with Chapter 6's rate window open (study "one-model-v7"): an agent's rates over its last 10
    responses (§4.2.1) or over its responses of the last 20 episodes (§6.1.2: "mean response rates are calculated
    over a rolling window of 20 episodes of interaction"), for Fig. 6.2's and Fig. 6.3's discovery and the
    mechanism's pre-discovery time (chains.emergence.RATES); T_dy 26-40 ms."""
    o = _around_the_one_model(trial, trial.suggest_float("dy_time_unit_s", 0.026, 0.040))
    o["metric.rates"] = trial.suggest_categorical("rates", list(RATES))
    return o


def suggest_v8(trial) -> dict:
    """v7 with §6.1.2's 20-episode rates fixed (study "one-model-v8"): v7 drew them in 7 of 42 trials and 5 of
    those failed the mechanism's band, so this looks for the points where they meet it; T_dy 24-40 ms."""
    o = _around_the_one_model(trial, trial.suggest_float("dy_time_unit_s", 0.024, 0.040))
    o["metric.rates"] = "20 episodes"
    return o


def suggest_v9(trial) -> dict:
    """v6's space with the action module open (study "one-model-v9"; the thesis gives the "turning around" and
    crash-recovery behaviours no numbers, §3.4.2 and line 762): the dance's orbit radius (8-14 cm) and speed
    (40-60 mm/s), and the crash recovery's back-off time (0.4-1.6 s) and speed (30-60 mm/s); T_dy 26-38 ms.
    Its objective does not see whether opposite experts still crash, and most of its best trials (a 0.4-0.5 s
    back-off) keep only a third of those crashes: check a candidate with bench/opposite_experts.py
    (docs/reproduction.md, "Study v9")."""
    o = _around_the_one_model(trial, trial.suggest_float("dy_time_unit_s", 0.026, 0.038))
    o["action.dance_orbit_radius"] = trial.suggest_float("dance_orbit_radius", 0.08, 0.14)
    o["action.dance_speed"] = trial.suggest_float("dance_speed", 0.04, 0.06)
    o["action.recovery_s"] = trial.suggest_float("recovery_s", 0.4, 1.6, step=0.1)
    o["action.recovery_speed"] = trial.suggest_float("recovery_speed", 0.03, 0.06)
    return o


V2_START = ((23.0, 0.05), (20.0, 0.03))  # enqueued first in v2: (input SNR dB, dy unit s)
SPACES = {"v1": ("one-model", suggest_v1), "v2": ("one-model-v2", suggest_v2), "v3": ("one-model-v3", suggest_v3),
          "v4": ("one-model-v4", suggest_v4), "v5": ("one-model-v5", suggest_v5),
          "v6": ("one-model-v6", suggest_v6), "v7": ("one-model-v7", suggest_v7),
          "v8": ("one-model-v8", suggest_v8), "v9": ("one-model-v9", suggest_v9)}
# spaces whose objective adds ll_chains (a chain programme costs about 2 trials)
SCORES_CHAINS = {"v3", "v4", "v5", "v6", "v7", "v8", "v9"}
AROUND_SIZES = {"emergence": 60, "pairs": 50}
SPACE_SIZES = {"v5": {"emergence": 60}, "v6": AROUND_SIZES, "v7": AROUND_SIZES, "v8": AROUND_SIZES,
               "v9": AROUND_SIZES}  # beyond search_sizes
# v3 starts from the first one model (v2's trial 6), measured again with its chain terms; so does v4, with the
# excitatory freeze
V3_START = {"noise_reference": "signal", "dy_time_unit_s": 0.04, "reward": "latched", "da_delay_s": 0.0,
            "dance_window_s": 0.6, "crash": "once", "start_separation": 0.25}
# the second one model: v4's trial 71 chosen by the rule of docs/model.md ("One model"), T_dy and start rounded
# (v4's trial 100)
V4_ONE_MODEL = {"noise_reference": "signal", "dy_time_unit_s": 0.0325, "reward": "latched", "da_delay_s": 0.0,
                "dance_window_s": 0.6, "crash": "once", "start_separation": 0.385}
# v5 starts from it, then the same with its noise measured through the current weights
V5_START = ({"noise_weights": "initial", **{k: V4_ONE_MODEL[k] for k in ("dy_time_unit_s", "dance_window_s", "crash",
                                                                            "start_separation")}},)
V5_START += ({**V5_START[0], "noise_weights": "current"},)
# the one model: v5's trial 35, the best of v5's five best trials measured again on fresh seeds
# (bench/confirm_one_model.py), T_dy and start rounded; its crash "while touching" is written "once", the same
# model: under the latch every crash reading delivers the same DA (test_observer's
# test_under_the_latch_the_crash_readings_learn_the_same). v6-v9 start from it.
ONE_MODEL = {"noise_weights": "current", "dy_time_unit_s": 0.0315, "dance_window_s": 0.8, "crash": "once",
             "start_separation": 0.345}


# ---- log-likelihoods of the thesis's figures ----------------------------------------------------------

def ll_vat(full: int, n: int, t_wmax_min: list) -> float:
    """log P(>= 9 of 10 runs at 100 %) with our share, plus log P(Fig. 4.8's one run reaches w_max "around
    t = 8 m", read as 6.5-9.5 min) with our share of runs there (both add-half smoothed)."""
    p = (full + 0.5) / (n + 1)
    near = sum(VAT_WMAX_MIN[0] <= t <= VAT_WMAX_MIN[1] for t in t_wmax_min if t is not None)
    return float(np.log(stats.binom.sf(8, THESIS_N["vat"], p)) + np.log((near + 0.5) / (n + 1)))


def ll_pairs(values: dict) -> float:
    """Sum over 5/7/10/12 min of log N(thesis mean; our mean, our sd / sqrt(50)), sd floored at 0.02."""
    total = 0.0
    for minute, target in THESIS_PAIRS.items():
        x = np.asarray(values[minute], dtype=float)
        sd = max(float(np.std(x, ddof=1)) if len(x) > 1 else 0.0, 0.02)
        se = sd * math.sqrt(1 / THESIS_N["pairs"] + 1 / len(x))
        total += float(stats.norm.logpdf(target, float(np.mean(x)), se))
    return total


def ll_fig62(times_s: list, n: int) -> float:
    """Multinomial log-probability of the thesis's 60 pairs' bin counts under our discovery times."""
    found = np.asarray([t / 60 for t in times_s if t is not None])
    edges = (0.0,) + FIG62_EDGES_MIN
    counts = [np.sum((found >= lo) & (found < hi)) if hi < 60 else np.sum((found >= lo) & (found <= hi))
              for lo, hi in zip(edges[:-1], edges[1:])] + [n - len(found)]
    p = (np.asarray(counts, dtype=float) + 0.5) / (n + 0.5 * len(counts))
    return float(stats.multinomial.logpmf(FIG62_COUNTS, sum(FIG62_COUNTS), p))


def ll_fig63(conditions: list[list], n: int, reps: int = 400, seed: int = 0) -> tuple[float, dict]:
    """Per condition log P(20/20 discover); per thesis ordering log P(a 20-pair sample's median shows it)."""
    total, parts = 0.0, {}
    for (r, p), times in zip(CONDITIONS, conditions):
        share = (sum(t is not None for t in times) + 0.5) / (n + 1)
        parts[f"all found ({r}, {p})"] = THESIS_N["fig63"] * math.log(share)
    rng = np.random.default_rng(seed)

    def medians(times):
        x = np.array([math.inf if t is None else t for t in times])
        return np.median(rng.choice(x, size=(reps, THESIS_N["fig63"])), axis=1)

    m = [medians(times) for times in conditions]
    for label, slow, fast in (("lower reward slower at DA_p -0.5", 2, 0), ("lower reward slower at DA_p -1", 3, 1),
                              ("stronger punishment slower at DA_r 1", 1, 0),
                              ("stronger punishment slower at DA_r 0.5", 3, 2)):
        parts[label] = math.log((np.sum(m[slow] > m[fast]) + 1) / (reps + 1))
    total = sum(parts.values())
    return total, parts


def ll_chains(failed_1m_gen1: int, failed_by_9: dict, n: int) -> dict:
    """Fig. 5.4's terms from n chains per learning time: log P("nearly all", 9 or 10 of 10, 1-minute chains failed
    at generation 1) and, per time the thesis counts (12 min: 4 of 10; 15 and 20 min: none), the binomial
    log-probability of its count by generation 9, under our add-half smoothed shares."""
    share = lambda k: (k + 0.5) / (n + 1)  # noqa: E731
    parts = {"1m nearly all failed at generation 1": float(np.log(stats.binom.sf(8, 10, share(failed_1m_gen1))))}
    for t, (k, total) in THESIS_FAILED_BY_9.items():
        parts[f"{t} {k}/{total} failed by generation 9"] = float(stats.binom.logpmf(k, total, share(failed_by_9[t])))
    return parts


def measure_chains(overrides: dict, seed0: int = SEEDS["chains"], n: int = 10) -> dict:
    """n expert-started chains (R and L alternating, chain i on seed0 + i) at 1 min (to generation 1) and at 12,
    15 and 20 min (A0 and 9 learners, as `run thesis`): failed counts and ll_chains."""
    _, brain, _ = build({k: v for k, v in overrides.items() if not k.startswith("pair.")})
    seeds = list(range(seed0, seed0 + n))
    initials = ["R" if i % 2 == 0 else "L" for i in range(n)]

    def failed(minutes: float, generations: int) -> int:
        chains = run_chains(seeds, initials, generations, pair_config(overrides, t_learn_s=minutes * 60), brain)
        return round(fail_rate_by_generation(chains)[-1] * n)

    first = failed(1, 2)
    by_9 = {t: failed(float(t.rstrip("m")), 10) for t in THESIS_FAILED_BY_9}
    return {"failed_1m_gen1": first, "failed_by_9": by_9, "n": n, "ll": ll_chains(first, by_9, n)}


# ---- one trial -------------------------------------------------------------------------------------------

class Screened(Exception):
    """A trial stopped early by a screen (Screen); ``partial`` holds what was measured."""

    def __init__(self, reason: str, partial: dict):
        super().__init__(reason)
        self.reason, self.partial = reason, partial


@dataclasses.dataclass(frozen=True)
class Screen:
    """Cheap parts first; stop a trial that already misses a target by far. The cut-offs are where a term alone
    costs more than trial 0's whole gap to a perfect fit (log-likelihood < -4.5 for the vat, < -13 for one
    Fig. 6.3 condition), not tuned to any trial."""
    vat_min_full: int = 5               # of 10 runs at 100 %: P(>= 9 of 10) < 0.011 below it
    half_reward_min_found: int = 10     # of 20 pairs at (DA_r 0.5, DA_p -1): 20 * log(share) < -13 below it


HARDEST = (0.5, -1.0)     # every reading that met the mechanism so far lost this condition first


def search_sizes(scale: float = 1.0) -> dict:
    """Runs per part of a search trial (vat, isolated pairs, naive pairs of Fig. 6.2, pairs per Fig. 6.3 condition)."""
    return {"vat": 10, "pairs": max(4, round(20 * scale)), "emergence": max(4, round(40 * scale)),
            "conditions": max(4, round(20 * scale))}


def evaluate(overrides: dict, scale: float = 1.0, screen: Screen | None = None, seeds: dict = SEEDS,
             sizes: dict | None = None) -> dict:
    """Every term of the objective, on the search seeds unless ``seeds`` gives each part's first seed (and
    ``sizes`` its runs: search_sizes). With a screen the vat and the (0.5, -1) condition run first and a trial
    that misses either cut-off raises Screened; the measurements are the same either way (each part has its own
    seeds)."""
    t0 = time.perf_counter()
    _, brain, _ = build({k: v for k, v in overrides.items() if not k.startswith("pair.")})
    rates = overrides.get("metric.rates", DEFAULT_RATES)   # Chapter 6's rate window (chains.emergence.RATES)
    sizes = sizes or search_sizes(scale)
    n_vat, n_pairs, n_em, n_cond = sizes["vat"], sizes["pairs"], sizes["emergence"], sizes["conditions"]
    out = {}
    vat_seeds = range(seeds["vat"], seeds["vat"] + n_vat)
    vat, _ = run_vat(vat_seeds, ["R"] * n_vat, VatConfig(minutes=10), brain)
    full = sum(response_rates(r.responses, 540, 600)["R"] == 1.0 for r in vat)
    t_wmax = [None if r.t_wmax_s is None else r.t_wmax_s / 60 for r in vat]
    reached = [t for t in t_wmax if t is not None]
    out["vat"] = {"full": full, "n": n_vat, "t_wmax_min": t_wmax,
                  "median_t_wmax_min": float(np.median(reached)) if reached else None}
    if screen and full < screen.vat_min_full:
        raise Screened(f"vat {full}/{n_vat} at 100 %", out)
    hour = pair_config(overrides, t_learn_s=3600.0)

    def condition(r, p):
        cond = dataclasses.replace(hour, task=dataclasses.replace(hour.task, da_reward=r, da_punish=p))
        found = run_emergence(range(seeds["conditions"], seeds["conditions"] + n_cond), cond, brain, 0.8, rates=rates)
        return [d.discovered_s for d in found]

    times_of = {}
    if screen:
        times_of[HARDEST] = condition(*HARDEST)
        got = sum(t is not None for t in times_of[HARDEST])
        if got < screen.half_reward_min_found:
            out["fig63_hardest"] = {"found": got, "n": n_cond}
            raise Screened(f"{got}/{n_cond} discover at {HARDEST}", out)
    pair_seeds = list(range(seeds["pairs"], seeds["pairs"] + n_pairs))
    runs, _ = run_pairs(pair_seeds, ["R" if s % 2 == 0 else "L" for s in pair_seeds], pair_config(overrides, t_learn_s=720.0),
                        brain)
    pairs = {m: [success_at(r, m * 60) for r in runs] for m in THESIS_PAIRS}
    pairs = {m: [0.0 if math.isnan(v) else v for v in vals] for m, vals in pairs.items()}
    out["pairs"] = {m: float(np.mean(v)) for m, v in pairs.items()}
    kept = []
    found = run_emergence(range(seeds["emergence"], seeds["emergence"] + n_em), hour, brain, 0.9, keep_runs=kept,
                          rates=rates)
    times = [d.discovered_s for d in found]
    ends = [t for t, _ in kept[0].episode_success]
    mech = summarise_mechanism([pair_mechanism(r, ends, hour.t_reset_s, rates=rates) for r in kept])
    got = sorted(t for t in times if t is not None)
    out["fig62"] = {"found": len(got), "n": n_em, "first": got[0] / 60 if got else None,
                    "median": float(np.median([math.inf if t is None else t for t in times])) / 60,
                    "last": got[-1] / 60 if got else None}
    out["mechanism"] = {"crash_to_dance": mech["crash_to_dance_ratio"],
                        "band": mech["ratio_band"]["share_of_time"], "no_meeting": mech["no_meeting_share"],
                        "holds": mech["mechanism"]["holds"]}
    conditions = [times_of[c] if c in times_of else condition(*c) for c in CONDITIONS]
    out["fig63"] = [{"found": sum(t is not None for t in c), "n": n_cond,
                     "median": float(np.median([math.inf if t is None else t for t in c])) / 60} for c in conditions]
    fig63, parts = ll_fig63(conditions, n_cond)
    out["ll"] = {"vat": ll_vat(full, n_vat, t_wmax), "pairs": ll_pairs(pairs), "fig62": ll_fig62(times, n_em),
                 "fig63": fig63}
    out["ll_fig63_parts"] = parts
    out["ll_total"] = sum(out["ll"].values())
    out["wall_s"] = time.perf_counter() - t0
    return out


def constraints(mechanism: dict) -> dict:
    """The §6.1.2 mechanism as Optuna constraints, each <= 0 when it holds."""
    ratio, band = mechanism["crash_to_dance"], mechanism["band"]
    return {"crash decrease >= dance increase / 3": 1 / 3 - (ratio if ratio is not None else -1.0),
            "ratio in band > half the time": 0.5 - (band if band is not None else 0.0)}


def objective(trial, scale: float, suggest=suggest_v1, screen: Screen | None = None, chains: bool = False,
              sizes: dict | None = None) -> float:
    import optuna

    overrides = suggest(trial)
    trial.set_user_attr("overrides", overrides)
    try:
        result = evaluate(overrides, scale, screen, sizes=sizes)
    except Screened as stop:
        # what was measured, and a partial log-likelihood for the sampler to rank the pruned trial by; marked
        # infeasible (the mechanism was not measured), so it ranks below every measured trial
        partial = stop.partial
        ll = ll_vat(partial["vat"]["full"], partial["vat"]["n"], partial["vat"]["t_wmax_min"])
        if "fig63_hardest" in partial:
            h = partial["fig63_hardest"]
            ll += THESIS_N["fig63"] * math.log((h["found"] + 0.5) / (h["n"] + 1))
        trial.set_user_attr("screened", stop.reason)
        trial.set_user_attr("partial", json.loads(json.dumps(partial, default=float)))
        trial.report(ll, 0)
        for key in constraints({"crash_to_dance": None, "band": None}):
            trial.set_constraint(key, 1.0)
        raise optuna.TrialPruned(stop.reason) from None
    if chains:
        result["chains"] = measure_chains(overrides)
        result["ll_total_with_chains"] = result["ll_total"] + sum(result["chains"]["ll"].values())
    trial.set_user_attr("result", json.loads(json.dumps(result, default=float)))
    for key, value in constraints(result["mechanism"]).items():
        trial.set_constraint(key, value)
    return result["ll_total_with_chains"] if chains else result["ll_total"]


def copy_measured(study, source, numbers, suggest) -> None:
    """Add trials of an earlier study whose reading lies in this study's space, with their measurements (the
    evaluation is deterministic on the same seeds, so a reading measured once need not be run again)."""
    import optuna

    done = {t.user_attrs.get("copied_from") for t in study.trials}
    for t in source.trials:
        if t.number not in numbers or t.user_attrs.get("result") is None or f"{source.study_name}#{t.number}" in done:
            continue
        probe = optuna.create_study(direction="maximize")
        probe.enqueue_trial({k: v for k, v in t.params.items()}, skip_if_exists=False)
        trial = probe.ask()
        overrides = suggest(trial)
        if pinned(overrides) != trial_overrides(t):
            raise ValueError(f"trial {t.number} of {source.study_name} is not a reading of this space")
        study.add_trial(optuna.trial.create_trial(
            params=trial.params, distributions=trial.distributions, value=t.value,
            user_attrs={**t.user_attrs, "copied_from": f"{source.study_name}#{t.number}"},
            constraints=t.constraints))


def fmt(x, d: int = 1) -> str:
    """A table cell's number: "-" for none or infinity."""
    return "-" if x is None or (isinstance(x, float) and math.isinf(x)) else f"{x:.{d}f}"


def result_cells(r: dict) -> str:
    """The vat, isolated-pair and Fig. 6.2 cells of a measured result, as every table prints them."""
    e = r["fig62"]
    return (f"{r['vat']['full']}/{r['vat']['n']}, {fmt(r['vat']['median_t_wmax_min'])} "
            f"| {' / '.join(fmt(r['pairs'][k], 2) for k in sorted(r['pairs'], key=float))} "
            f"| {e['found']}/{e['n']}, {fmt(e['first'])}/{fmt(e['median'])}/{fmt(e['last'])}")


def table(study) -> str:
    rows = ["| trial | objective: log-lik (vat / pairs / 6.2 / 6.3; + chains in v3, v4) | mechanism: crash/dance, band | vat 100 %, median t_wmax "
            "| pairs 5/7/10/12 | Fig. 6.2 found, first/median/last found (min) | Fig. 6.3 found of 20 (median) "
            "| chains failed: 1 min gen. 1; 12 / 15 / 20 min by gen. 9 (log-lik) | reading |", "|---" * 9 + "|"]
    # measured trials by objective, then the screened ones (their value is a partial log-likelihood)
    for t in sorted(study.trials, key=lambda t: (t.user_attrs.get("result") is None,
                                                 -(t.value if t.value is not None else -math.inf))):
        r = t.user_attrs.get("result")
        if r is None:
            part = t.user_attrs.get("partial")
            if part is not None:
                rows.append(f"| {t.number} | screened: {t.user_attrs['screened']} | - | {part['vat']['full']}/"
                            f"{part['vat']['n']}, {fmt(part['vat']['median_t_wmax_min'])} | - | - | - | - | "
                            f"{', '.join(f'{k}={v:.3g}' if isinstance(v, float) else f'{k}={v}' for k, v in t.params.items())} |")
            continue
        if t.user_attrs.get("copied_from"):
            t.number = f"{t.number} (= {t.user_attrs['copied_from']})"
        ll, m, ch = r["ll"], r["mechanism"], r.get("chains")
        chains = "-" if ch is None else (f"{ch['failed_1m_gen1']}; {' / '.join(str(v) for v in ch['failed_by_9'].values())}"
                                          f" ({fmt(sum(ch['ll'].values()))})")
        rows.append(
            f"| {t.number} | {fmt(t.value)} ({fmt(ll['vat'])} / {fmt(ll['pairs'])} / {fmt(ll['fig62'])} / "
            f"{fmt(ll['fig63'])}) | {fmt(m['crash_to_dance'], 3)}, {fmt(m['band'], 2)} | {result_cells(r)} "
            f"| {', '.join('%d (%s)' % (c['found'], fmt(c['median'])) for c in r['fig63'])} | {chains} "
            f"| {', '.join(f'{k}={v:.3g}' if isinstance(v, float) else f'{k}={v}' for k, v in t.params.items())} |")
    return "\n".join(rows)


def main() -> None:
    import optuna
    from optuna.storages.journal import JournalFileBackend, JournalStorage

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--trials", type=int, default=10, help="trials to add to the study (default 10)")
    parser.add_argument("--journal", default=str(Path(__file__).with_name("one_model_study.jsonl")))
    parser.add_argument("--space", choices=sorted(SPACES), default="v1",
                        help="v1: every reading (study one-model); v2: the space narrowed by v1 (study one-model-v2); "
                             "v3: v2 at the thesis's 10 dB, chain terms in the objective (study one-model-v3); v4: v3 "
                             "with the freeze on an excitatory weight at w_max only (study one-model-v4); v5: around v4's trial 71, "
                             "noise through the initial or current weights (study one-model-v5); v6: around v5's trial 35, "
                             "50 isolated pairs a trial (study one-model-v6); v7: v6 with Chapter 6's rate window open "
                             "(10 responses or 20 episodes; study one-model-v7); v8: v7 with the 20-episode rates fixed "
                             "(study one-model-v8); v9: v6 with the action module's dance and crash recovery open "
                             "(study one-model-v9)")
    parser.add_argument("--study", help="study name (default: the space's)")
    parser.add_argument("--scale", type=float, default=1.0, help="fraction of the per-trial sample sizes")
    parser.add_argument("--sampler-seed", type=int, default=13)
    parser.add_argument("--no-screen", action="store_true", help="v2: measure every trial in full")
    parser.add_argument("--table", action="store_true", help="print the trials as a markdown table")
    parser.add_argument("--stop-file", help="stop after the trial during which this file appears")
    parser.add_argument("--enqueue", action="append", default=[], metavar="JSON",
                        help='a reading to measure next, before the sampler\'s own (the parameters of --space, e.g. '
                             '\'{"noise_reference": "signal", "snr_db_signal": 10, ...}\'); repeatable')
    parser.add_argument("--chains", metavar="TRIALS",
                        help="comma-separated trial numbers: measure Fig. 5.4's chain terms on the search seeds for each "
                             "(kept in --chains-file) and print them beside the trial's objective")
    parser.add_argument("--chains-file", default=str(Path(__file__).with_name("one_model_chains.json")))
    args = parser.parse_args()
    readings = []
    for text in args.enqueue:
        try:
            readings.append(json.loads(text))
        except json.JSONDecodeError as exc:
            parser.error(f"--enqueue {text!r}: not JSON ({exc})")
        if not isinstance(readings[-1], dict):
            parser.error(f"--enqueue {text!r}: not a JSON object of parameters")
    name, suggest = SPACES[args.space]
    storage = JournalStorage(JournalFileBackend(args.journal))
    try:          # loading does not write to the journal; create_study(load_if_exists=True) appends a record each time
        study = optuna.load_study(study_name=args.study or name, storage=storage)
    except KeyError:
        study = optuna.create_study(study_name=args.study or name, storage=storage, direction="maximize")
    # the sampler's random state is not stored: offset its seed by the trials so far, or a continued study
    # would draw its first trials again
    study.sampler = optuna.samplers.TPESampler(seed=args.sampler_seed + len(study.trials), multivariate=True,
                                               n_startup_trials=8)
    screen = Screen() if args.space != "v1" and not args.no_screen else None
    if args.space in ("v3", "v4") and not study.trials:
        study.enqueue_trial(V3_START)
    if args.space == "v5" and not study.trials:
        for reading in V5_START:
            study.enqueue_trial(reading)
    one_model = {k: ONE_MODEL[k] for k in ("dy_time_unit_s", "dance_window_s", "start_separation")}
    if args.space in ("v6", "v8") and not study.trials:     # v8: the one model under the 20-episode rates
        study.enqueue_trial(one_model)
    if args.space == "v9" and not study.trials:      # the one model: ActionParams() as they are
        study.enqueue_trial({**one_model, **{k.split(".", 1)[1]: v for k, v in ACTION_BEFORE_V9.items()}})
    if args.space == "v7" and not study.trials:      # the one model under each rate window
        for rates in RATES:
            study.enqueue_trial({**one_model, "rates": rates})
    sizes = {**search_sizes(args.scale), **SPACE_SIZES.get(args.space, {})}
    if args.space == "v1" and not study.trials:
        # the pair constants as they are, so every later trial is compared with today's model; and the same
        # with DA latched, the one reading alone that met the mechanism and still discovered (docs/reproduction.md)
        today = {"noise_reference": "fixed", "noise_reference_power": 0.1, "snr_db": 10.0, "noise_correlation_s": 0.0,
                 "dy_time_unit_s": 0.05, "weight_rule": "magnitude", "reward": "every 0.1 s", "da_delay_s": 0.0,
                 "dance_window_s": 0.6, "crash": "once", "start_separation": 0.25}
        study.enqueue_trial(today)
        study.enqueue_trial({**today, "reward": "latched"})
    if args.space == "v2" and not study.trials:
        # trials 0 and 1 of v1 (today's constants; the same with DA latched) lie in this space: copied, not re-run
        v1 = optuna.load_study(study_name=SPACES["v1"][0], storage=storage)
        copy_measured(study, v1, {0, 1}, suggest)
        # then the reading the analysis points to (docs/reproduction.md): the vat passes with the magnitude rule and
        # noise against the stimulus current at >= 23 dB, and that noise lets half-reward pairs discover under a
        # latched DA
        for snr, dy in V2_START:
            study.enqueue_trial({"noise_reference": "input", "snr_db_input": snr, "dy_time_unit_s": dy,
                                 "reward": "latched", "da_delay_s": 0.0, "dance_window_s": 0.6, "crash": "once",
                                 "start_separation": 0.25})

    for reading in readings:
        study.enqueue_trial(reading, skip_if_exists=True)

    def stop_file(study, _trial):
        if args.stop_file and Path(args.stop_file).exists():
            study.stop()

    if args.trials:
        study.optimize(lambda t: objective(t, args.scale, suggest, screen, args.space in SCORES_CHAINS, sizes),
                       n_trials=args.trials,
                       callbacks=[stop_file])
    if args.table:
        print(table(study))
    if args.chains:
        print(chain_table(study, chain_trials(parser, study, args.chains), Path(args.chains_file)))


def chain_trials(parser, study, text: str) -> list[int]:
    """--chains' trial numbers, each a measured trial of the study; anything else ends in one parser error line."""
    numbers = []
    for item in text.split(","):
        try:
            number = int(item)
        except ValueError:
            parser.error(f"--chains {text!r}: {item!r} is not a trial number")
        if not 0 <= number < len(study.trials) or study.trials[number].value is None:
            parser.error(f"--chains: trial {number} of {study.study_name} is not a measured trial "
                         f"(the study has {len(study.trials)}; screened ones have no objective)")
        numbers.append(number)
    return numbers


def chain_table(study, numbers: list[int], path: Path) -> str:
    """Each trial's objective and its chain terms (measured once, kept in ``path``), and their sum."""
    kept = json.loads(path.read_text()) if path.exists() else {}
    rows = ["| trial | objective | chains failed: 1 min at gen. 1 / 12, 15, 20 min by gen. 9 (of 10) | chain log-lik "
            "| objective + chains |", "|---|---|---|---|---|"]
    for number in numbers:
        trial = study.trials[number]
        key = f"{study.study_name}#{number}"
        if key not in kept:
            kept[key] = {"overrides": trial_overrides(trial), **measure_chains(trial_overrides(trial))}
            path.write_text(json.dumps(kept, indent=1) + "\n")
        c = kept[key]
        ll = sum(c["ll"].values())
        rows.append(f"| {number} | {trial.value:.1f} | {c['failed_1m_gen1']} / "
                    f"{', '.join(str(v) for v in c['failed_by_9'].values())} | {ll:.1f} | {trial.value + ll:.1f} |")
    return "\n".join(rows)


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
