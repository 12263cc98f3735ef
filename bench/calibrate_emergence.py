"""Emergence and isolated pairs together: does a setting slow emergence without losing the pair curve?

    python bench/calibrate_emergence.py --spec "task.repeat_crash_s=0.1"
    python bench/calibrate_emergence.py --spec "" --spec "task.da_punish=-1" --conditions 40

Every setting is a set of overrides "group.field=value" on the experiments' own constants
(chains.pair.PAIR_TASK, PAIR_BRAIN, ActionParams()); an empty spec is those constants. For each it
measures, on the same seeds every time:

- isolated pairs (thesis Figs. 4.12-4.13): N runs (half R-, half L-expert) of 12 min, mean (sd) final
  success at 5, 7, 10 and 12 min read off the same runs (a t-minute run is the first t minutes of a
  longer one; bench/calibrate_pair.py --check-prefix);
- emergence (Fig. 6.2): M naive pairs x 60 min, pair rule at 90%: first / median (over all pairs,
  undiscovered counted as latest) / last discovery, pairs discovered, R / L;
- optionally (--conditions K) the four reward conditions of Fig. 6.3 at 80%, K pairs each: median.

Printed as one markdown row per setting.
"""
from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from calibrate_pair import parse_spec, success_at  # noqa: E402
from chains.emergence import RULES, median_discovery_time, run_emergence  # noqa: E402
from chains.pair import PAIR_BRAIN, PAIR_TASK, PairConfig, run_pairs  # noqa: E402
from controller.behaviours import ActionParams  # noqa: E402

THESIS_PAIRS = {5: 0.65, 7: 0.78, 10: 0.95, 12: 0.99}
CONDITIONS = [(1.0, -0.5), (1.0, -1.0), (0.5, -0.5), (0.5, -1.0)]


def groups_of(overrides: dict) -> dict:
    groups = {"task": {}, "brain": {}, "action": {}, "pair": {}, "metric": {}}   # metric.*: how a result is read
    for key, value in overrides.items():
        if key == "pair.da_latch":           # its key in the trials journaled before the latch became the observer's
            key = "task.da_latch"
        group, name = key.split(".", 1)
        groups[group][name] = value
    return groups


def build(overrides: dict):
    groups = groups_of(overrides)
    return (dataclasses.replace(PAIR_TASK, **groups["task"]), PAIR_BRAIN.replace(**groups["brain"]),
            dataclasses.replace(ActionParams(), **groups["action"]))


def pair_config(overrides: dict, **fields) -> PairConfig:
    """The pair experiment's configuration with the "pair.*" overrides (e.g. pair.crash_stall_s=1)."""
    task, _, action = build(overrides)
    return PairConfig(task=task, action=action, **{**groups_of(overrides)["pair"], **fields})


def emergence(seeds, config: PairConfig, brain, threshold: float, rule: str = "pair"):
    found = run_emergence(seeds, config, brain, threshold, rule=rule)
    times = [d.discovered_s for d in found if d.discovered_s is not None]
    return {"n": len(found), "found": len(times), "first": min(times, default=None),
            "median": median_discovery_time(times, len(found)), "last": max(times, default=None),
            "R": sum(d.direction == "R" for d in found), "L": sum(d.direction == "L" for d in found),
            "share20": sum(t <= 1200 for t in times) / len(found)}


def evaluate(overrides: dict, n_pairs: int, n_emergence: int, n_conditions: int, seed0: int,
             emergence_seed0: int, conditions_seed0: int, conditions_rule: str = "pair") -> dict:
    _, brain, _ = build(overrides)
    t0 = time.perf_counter()
    seeds = list(range(seed0, seed0 + n_pairs))
    experts = ["R" if s % 2 == 0 else "L" for s in seeds]
    runs, _ = run_pairs(seeds, experts, pair_config(overrides, t_learn_s=12 * 60), brain)
    out = {"pairs": {m: (float(np.mean([success_at(r, m * 60) for r in runs])),
                         float(np.std([success_at(r, m * 60) for r in runs]))) for m in THESIS_PAIRS}}
    out["crash_da"] = float(np.mean([sum(da for _, _, k, da in r.outcomes if k in ("crash", "stall")) for r in runs]))
    hour = pair_config(overrides, t_learn_s=3600.0)
    out["emergence"] = emergence(range(emergence_seed0, emergence_seed0 + n_emergence), hour, brain, 0.9)
    out["conditions"] = []
    for r, p in CONDITIONS[:4] if n_conditions else []:
        cond = dataclasses.replace(hour, task=dataclasses.replace(hour.task, da_reward=r, da_punish=p))
        found = emergence(range(conditions_seed0, conditions_seed0 + n_conditions), cond, brain, 0.8, conditions_rule)
        out["conditions"].append(found)
    out["wall"] = time.perf_counter() - t0
    return out


def minutes(t):
    return "-" if t is None else f"{t / 60:.1f}"


def row(label: str, r: dict) -> str:
    e = r["emergence"]
    cells = [label] + [f"{r['pairs'][m][0]:.2f} ({r['pairs'][m][1]:.2f})" for m in THESIS_PAIRS]
    cells += [f"{minutes(e['first'])} / {minutes(e['median'])} / {minutes(e['last'])}",
              f"{e['found']}/{e['n']}, {e['R']}/{e['L']}", f"{e['share20']:.2f}",
              " / ".join(f"{minutes(c['median'])} ({c['found']}/{c['n']})" for c in r["conditions"]) or "-", f"{r['crash_da']:.1f}", f"{r['wall']:.0f}"]
    return "| " + " | ".join(cells) + " |"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--spec", action="append", default=[], help='"group.field=value,..." (repeatable)')
    parser.add_argument("--pairs", type=int, default=50, help="isolated pairs per setting")
    parser.add_argument("--emergence", type=int, default=60, help="naive pairs per setting")
    parser.add_argument("--conditions", type=int, default=0, help="pairs per Fig. 6.3 reward condition (0: skip)")
    parser.add_argument("--seed0", type=int, default=0, help="first isolated-pair seed")
    parser.add_argument("--emergence-seed0", type=int, default=1000, help="first naive-pair seed")
    parser.add_argument("--conditions-seed0", type=int, default=2000, help="first seed of each reward condition")
    parser.add_argument("--conditions-rule", choices=RULES, default="pair",
                        help="discovery rule of the Fig. 6.3 conditions (chains.emergence.discovery; default pair)")
    args = parser.parse_args()
    print("| setting | " + " | ".join(f"pairs {m} min" for m in THESIS_PAIRS)
          + " | emergence first / median / last (min) | found, R/L | by 20 min"
          + " | Fig. 6.3 medians (found) (1,-.5) (1,-1) (.5,-.5) (.5,-1) | crash DA per 12-min pair | wall s |")
    print("|---" * 11 + "|")
    print("| thesis | " + " | ".join(f"{v:.2f}" for v in THESIS_PAIRS.values())
          + " | 8 / 22 / 47 | 60/60, 27/33 | ~0.3 | slower with lower reward, stronger punishment | - | - |",
          flush=True)
    for spec in args.spec or [""]:
        print(row(spec or "(pair constants)", evaluate(parse_spec(spec), args.pairs, args.emergence,
                                                       args.conditions, args.seed0, args.emergence_seed0,
                                                       args.conditions_seed0, args.conditions_rule)), flush=True)


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
