"""Calibration of the isolated-pair experiment (thesis §4.2, Figs. 4.11-4.13).

    python bench/calibrate_pair.py                       # every named candidate, 16 runs each
    python bench/calibrate_pair.py --runs 50 --only recommended "low-noise, 0.6" lead
    python bench/calibrate_pair.py --spec "task.repeat_dance_s=0.5,brain.inhibitory_plasticity=0"
    python bench/calibrate_pair.py --list
    python bench/calibrate_pair.py --spec "task.repeat_dance_s=0.1,proto.reward_cap_s=2"   # bench-only prototype

For each candidate setting it runs N isolated pairs (seeds 0..N-1, R-expert
for even seeds and L-expert for odd ones, t_reset = 15 s) for the longest
learning time asked for (default 15 min) and reads the final success rate at
every shorter learning time off the same runs: the simulation is
deterministic and per-run, so the first t minutes of a long run *are* a run
of t minutes, and "final success at t" is the mean rolling success (last 10
responses) over the episodes ending in (t - 2 min, t], exactly as
chains.pair.run_pairs computes final_success for a run of length t. (Checked
with --check-prefix.) It also runs the same seeds without learning for the
baseline, and the brain-in-a-vat check (seeds 0-19, R rewarded, 10 min).

Printed as markdown: mean (sd) final success per learning time; baseline;
which weight reached w_max first (most common) and the median time; how many
runs had the rewarded input weight (w12 for R, w13 for L) first; the median
time after which the learner gave only the expert's response ("only-correct
from"); and the vat's median t_wmax and count of runs at 100% R in the last
minute.

A setting is a set of overrides "group.field=value": group is task
(chains.observer.TaskParams), brain (controller.params.BrainParams) or
action (controller.behaviours.ActionParams); value "none" is None, 0/1 or
true/false for booleans.
"""
from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import chains.inprocess_rig  # noqa: E402
from chains.observer import OUTCOME_DANCE, Judgement, RewardObserver, TaskParams  # noqa: E402
from chains.pair import PairConfig, run_pairs  # noqa: E402
from chains.vat import VatConfig, response_rates, run_vat  # noqa: E402
from controller.behaviours import ActionParams  # noqa: E402
from controller.params import BrainParams  # noqa: E402

THESIS = {5: (0.65, 0.17), 7: (0.78, 0.18), 10: (0.95, 0.10), 12: (0.99, 0.05)}
NAMES = {(0, 1): "w12", (0, 2): "w13", (1, 2): "w23", (2, 1): "w32", (1, 3): "w24", (2, 4): "w35"}

# (label, overrides): the readings tried, in the order of docs/pair-calibration-notes.md.
WINDOW_1S = {"task.dance_window_s": 1.0, "task.dance_bearing_deg": 30.0, "task.dance_heading_deg": 15.0}
WINDOW_06S = {"task.dance_window_s": 0.6, "task.dance_bearing_deg": 20.0, "task.dance_heading_deg": 10.0}
RECOMMENDED = {"task.repeat_dance_s": 0.1, **WINDOW_1S, "brain.dy_time_unit_s": 0.05,
               "brain.noise_reference": "fixed", "brain.noise_reference_power": 0.1}

CANDIDATES = [
    ("thesis-literal: one reward per interaction", {}),
    ("lead: reward every tick (0.1 s)", {"task.repeat_dance_s": 0.1}),
    ("every 0.5 s", {"task.repeat_dance_s": 0.5}),
    ("every 1 s", {"task.repeat_dance_s": 1.0}),
    ("every tick, no inhibitory plasticity", {"task.repeat_dance_s": 0.1, "brain.inhibitory_plasticity": False}),
    ("every tick, dy per 35 ms", {"task.repeat_dance_s": 0.1, "brain.dy_time_unit_s": 0.035}),
    ("every tick, dy per 35 ms, no inh. plast.",
     {"task.repeat_dance_s": 0.1, "brain.dy_time_unit_s": 0.035, "brain.inhibitory_plasticity": False}),
    ("every tick, fixed noise power 1", {"task.repeat_dance_s": 0.1, "brain.noise_reference": "fixed"}),
    ("every tick, 1 s window, no inh. plast.",
     {"task.repeat_dance_s": 0.1, "brain.inhibitory_plasticity": False, **WINDOW_1S}),
    ("every tick, dy 45 ms, fixed noise 1, no inh. plast.",
     {"task.repeat_dance_s": 0.1, "brain.inhibitory_plasticity": False, "brain.noise_reference": "fixed",
      "brain.dy_time_unit_s": 0.045}),
    # the low-noise family: fixed reference power 0.1 (sigma = 0.1), dy per 50 ms
    ("recommended: every tick, 1 s window, dy 50 ms, fixed noise 0.1", {**RECOMMENDED}),
    ("low-noise, 2 s window (observer defaults but repeat)",
     {k: v for k, v in RECOMMENDED.items() if not k.startswith("task.dance")}),
    ("low-noise, 0.6 s window", {**RECOMMENDED, **WINDOW_06S}),
    ("low-noise, no inh. plast.", {**RECOMMENDED, "brain.inhibitory_plasticity": False}),
    ("low-noise, dy 35 ms (vat t_wmax ~7.4 min)", {**RECOMMENDED, "brain.dy_time_unit_s": 0.035}),
]


class CappedRewardObserver(RewardObserver):
    """PROTOTYPE reward-server reading, for this bench only (not in chains/observer.py): a dance is
    rewarded as the observer says (every repeat_dance_s), but only for the first `cap_s` seconds after its
    first reward in the interaction; later dance ticks give no DA. Set with the pseudo-override
    "proto.reward_cap_s=<s>"."""

    cap_s = None

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._first_reward = np.full(self.n_arenas, -np.inf)

    def reset(self, arenas=None) -> None:
        super().reset(arenas)
        if hasattr(self, "_first_reward"):
            mask = np.ones(self.n_arenas, dtype=bool) if arenas is None else np.zeros(self.n_arenas, dtype=bool)
            if arenas is not None:
                mask[np.asarray(arenas)] = True
            self._first_reward[mask] = -np.inf

    def update(self, t, poses) -> Judgement:
        out = super().update(t, poses)
        dance = out.outcome == OUTCOME_DANCE
        new = dance & ~np.isfinite(self._first_reward)
        self._first_reward[new] = t
        da = out.da.copy()
        da[dance & (t - self._first_reward > self.cap_s + 1e-9)] = 0.0
        return dataclasses.replace(out, pair_da=da[:, None], robot_da=np.repeat(da[:, None], 2, axis=1))


def parse_value(text: str):
    low = text.strip().lower()
    if low == "none":
        return None
    if low in ("true", "false"):
        return low == "true"
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text.strip()


def parse_spec(spec: str) -> dict:
    out = {}
    for item in filter(None, (s.strip() for s in spec.split(","))):
        key, value = item.split("=", 1)
        out[key.strip()] = parse_value(value)
    return out


def build(overrides: dict) -> tuple[TaskParams, BrainParams, ActionParams]:
    groups = {"task": {}, "brain": {}, "action": {}, "proto": {}}
    for key, value in overrides.items():
        group, name = key.split(".", 1)
        groups[group][name] = value
    bools = {f.name for f in dataclasses.fields(BrainParams) if f.type in (bool, "bool")}
    for name in bools & set(groups["brain"]):
        groups["brain"][name] = bool(groups["brain"][name])
    for name in ("steps_per_tick", "rest_iterations"):
        if name in groups["brain"]:
            groups["brain"][name] = int(groups["brain"][name])
    cap = groups["proto"].get("reward_cap_s")
    if cap is not None:
        CappedRewardObserver.cap_s = float(cap)
        chains.inprocess_rig.RewardObserver = CappedRewardObserver
    else:
        chains.inprocess_rig.RewardObserver = RewardObserver
    return TaskParams(**groups["task"]), BrainParams(**groups["brain"]), ActionParams(**groups["action"])


def success_at(run, t_s: float, window_s: float = 120.0):
    tail = [s for t, s in run.episode_success if t_s - window_s < t <= t_s + 1e-9 and s is not None]
    return float(np.mean(tail)) if tail else float("nan")


def first_wmax(run, w_max: float):
    for e, w in enumerate(run.episode_weights):
        hit = np.argwhere(np.abs(w) >= w_max - 1e-9)
        if len(hit):
            i, j = hit[0]
            return NAMES.get((int(i), int(j)), f"w{i + 1}{j + 1}"), run.episode_success[e][0] / 60
    return None, None


def only_correct_from(run):
    """Time (min) after which every learner response equals the expert's; None if the last one is wrong."""
    wrong = [t for t, _, x in run.responses if x != run.expert]
    if run.responses and run.responses[-1][2] != run.expert:
        return None
    return (max(wrong) if wrong else 0.0) / 60


def vat_check(brain: BrainParams, n: int = 20):
    runs, _ = run_vat(range(n), ["R"] * n, VatConfig(), brain)
    t = [r.t_wmax_s / 60 for r in runs if r.t_wmax_s is not None]
    full = sum(response_rates(r.responses, 540, 600)["R"] == 1.0 for r in runs)
    frozen, _ = run_vat(range(n), ["R"] * n, VatConfig(learning=False), brain)
    null = statistics.fmean(response_rates(r.responses, 0, 600)["N"] for r in frozen)
    return (statistics.median(t) if t else float("nan")), len(t), full, null


def evaluate(label: str, overrides: dict, runs_n: int, minutes, with_vat: bool, seed0: int = 0) -> dict:
    task, brain, action = build(overrides)
    seeds = list(range(seed0, seed0 + runs_n))
    experts = ["R" if s % 2 == 0 else "L" for s in seeds]
    t_max = max(minutes)
    t0 = time.perf_counter()
    runs, _ = run_pairs(seeds, experts, PairConfig(t_learn_s=t_max * 60, task=task, action=action), brain)
    base, _ = run_pairs(seeds, experts, PairConfig(t_learn_s=12 * 60, learning=False, task=task, action=action),
                        brain)
    out = {"label": label, "overrides": overrides, "n": runs_n}
    for m in minutes:
        fs = np.array([success_at(r, m * 60) for r in runs])
        out[m] = (float(np.nanmean(fs)), float(np.nanstd(fs)))
    # baseline: mean rolling success over all episodes of the non-learning 12-min runs (after the first 10)
    out["baseline"] = float(np.mean([s for r in base for _, s in r.episode_success[10:] if s is not None]))
    firsts = [first_wmax(r, brain.w_max) for r in runs]
    hit = [(w, t) for w, t in firsts if w is not None]
    out["reached"] = len(hit)
    out["first"] = max(set(w for w, _ in hit), key=[w for w, _ in hit].count) if hit else "-"
    out["t_first"] = statistics.median(t for _, t in hit) if hit else float("nan")
    out["input_first"] = sum(w == ("w12" if r.expert == "R" else "w13") for r, (w, _) in zip(runs, firsts))
    oc = [only_correct_from(r) for r in runs]
    done = [t for t in oc if t is not None]
    out["only_correct"] = (statistics.median(done) if done else float("nan"), len(done))
    fw = np.array([r.final_weights for r in runs])
    rew_in = [fw[k, 0, 1] if r.expert == "R" else fw[k, 0, 2] for k, r in enumerate(runs)]
    oth_in = [fw[k, 0, 2] if r.expert == "R" else fw[k, 0, 1] for k, r in enumerate(runs)]
    rew_out = [fw[k, 1, 3] if r.expert == "R" else fw[k, 2, 4] for k, r in enumerate(runs)]
    oth_out = [fw[k, 2, 4] if r.expert == "R" else fw[k, 1, 3] for k, r in enumerate(runs)]
    inh = [max(abs(fw[k, 1, 2]), abs(fw[k, 2, 1])) for k in range(len(runs))]
    out["weights"] = (np.mean(rew_in), np.mean(oth_in), np.mean(rew_out), np.mean(oth_out), np.mean(inh))
    # observer sanity: share of episodes with a dance reward in which the learner's first response was wrong
    # (or null), and share of episodes with a correct first response that got no dance reward
    bad = good_missed = n_wrong = n_right = 0
    for r in runs:
        first, danced = {}, set()
        for _, ep, x in r.responses:
            first.setdefault(ep, x)
        for _, ep, kind, _ in r.outcomes:
            if kind == "dance":
                danced.add(ep)
        for ep, x in first.items():
            if x == r.expert:
                n_right += 1
                good_missed += ep not in danced
            else:
                n_wrong += 1
                bad += ep in danced
    out["observer"] = (bad / max(n_wrong, 1), good_missed / max(n_right, 1))
    out["vat"] = vat_check(brain) if with_vat else None
    out["wall"] = time.perf_counter() - t0
    return out


def fmt_row(r: dict, minutes) -> str:
    cells = [r["label"], str(r["n"])]
    cells += [f"{r[m][0]:.2f} ({r[m][1]:.2f})" for m in minutes]
    cells.append(f"{r['baseline']:.2f}")
    cells.append(f"{r['first']} {r['t_first']:.1f} ({r['reached']}/{r['n']})")
    cells.append(f"{r['input_first']}/{r['n']}")
    oc, k = r["only_correct"]
    cells.append(f"{oc:.1f} ({k}/{r['n']})")
    cells.append("{:.1f} / {:.1f} / {:.1f} / {:.1f} / {:.1f}".format(*r["weights"]))
    cells.append("{:.2f} / {:.2f}".format(*r["observer"]))
    if r["vat"] is None:
        cells.append("-")
    else:
        med, reached, full, null = r["vat"]
        cells.append(f"{med:.1f} min ({reached}/20), {full}/20 at 100% R, null {null:.2f}")
    return "| " + " | ".join(cells) + " |"


def header(minutes) -> str:
    cols = ["setting", "N"] + [f"{m} min" for m in minutes] + [
        "baseline", "first at w_max, median min (runs)", "rewarded input first",
        "only-correct from, median min (runs)", f"w_in rew. / other, w_out rew. / other, max inh at {max(minutes)} min",
        "dance reward after wrong response / correct response unrewarded", "vat (20 runs): median t_wmax (reached), 100% R last min, null rate without learning"]
    return "| " + " | ".join(cols) + " |\n|" + "---|" * len(cols)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=int, default=16, help="runs per setting (even: half R-, half L-expert)")
    parser.add_argument("--minutes", type=float, nargs="+", default=[5, 7, 10, 12, 15])
    parser.add_argument("--only", nargs="+", help="run only the named candidates (label prefixes)")
    parser.add_argument("--spec", action="append", default=[],
                        help='extra setting "group.field=value,..." (repeatable); label = the spec')
    parser.add_argument("--no-vat", action="store_true", help="skip the brain-in-a-vat check")
    parser.add_argument("--seed0", type=int, default=0)
    parser.add_argument("--list", action="store_true", help="list the named candidates and exit")
    parser.add_argument("--check-prefix", action="store_true",
                        help="verify that a t-minute run equals the first t minutes of a longer run")
    args = parser.parse_args()
    minutes = [int(m) if float(m).is_integer() else m for m in args.minutes]
    if args.list:
        for label, ov in CANDIDATES:
            print(f"{label}: {ov}")
        return
    if args.check_prefix:
        task, brain, action = build({"task.repeat_dance_s": 0.1})
        seeds = list(range(8))
        ex = ["R" if s % 2 == 0 else "L" for s in seeds]
        short, _ = run_pairs(seeds, ex, PairConfig(t_learn_s=300, task=task), brain)
        long, _ = run_pairs(seeds, ex, PairConfig(t_learn_s=600, task=task), brain)
        print("5-min final success:", [round(r.final_success, 4) for r in short])
        print("prefix of 10-min   :", [round(success_at(r, 300), 4) for r in long])
        return
    chosen = [(label, ov) for label, ov in CANDIDATES
              if not args.only or any(label.startswith(p) for p in args.only)]
    chosen += [(spec, parse_spec(spec)) for spec in args.spec]
    print(header(minutes))
    print("| thesis (Figs. 4.12, 4.13) | 50 | " + " | ".join(
        f"{THESIS[m][0]:.2f} ({THESIS[m][1]:.2f})" if m in THESIS else "~1" for m in minutes)
          + " | <0.5 | w13 ~11 (Fig. 4.11) | w13 | ~6 | - | - | ~8 min, 100% R, null 0.02 |", flush=True)
    for label, ov in chosen:
        r = evaluate(label, ov, args.runs, minutes, not args.no_vat, args.seed0)
        print(fmt_row(r, minutes), flush=True)
        print(f"<!-- {label}: {ov}; wall {r['wall']:.0f} s -->", file=sys.stderr, flush=True)


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
