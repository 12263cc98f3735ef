"""`python -m chains bench`: speed of the isolated-pair simulation (a benchmark, not a test).

single_pair_rtf: simulated seconds per wall second for ONE learner-expert pair,
everything included (physics, IR sensing, brain, behaviours, observer).
batch256_aggregate_rtf: 256 pairs stepped together, simulated pair-seconds per
wall second. Medians over repeats, measured in one run; JIT warm-up excluded.
"""
from __future__ import annotations

import json
import os
import statistics
import time

from .pair import PairConfig, run_pairs

GOALS = {"single_pair_rtf": 1000.0, "batch256_aggregate_rtf": 5000.0}


def _rtf(n_pairs: int, sim_s: float) -> float:
    seeds = list(range(n_pairs))
    experts = ["R" if i % 2 == 0 else "L" for i in range(n_pairs)]
    t0 = time.perf_counter()
    run_pairs(seeds, experts, PairConfig(t_learn_s=sim_s))
    return n_pairs * sim_s / (time.perf_counter() - t0)


def measure(repeats: int = 3, single_s: float = 120.0, batch_s: float = 30.0) -> dict:
    _rtf(2, 3.0)                                   # compile / load the numba cache
    single = [_rtf(1, single_s) for _ in range(repeats)]
    batch = [_rtf(256, batch_s) for _ in range(repeats)]
    out = {
        "single_pair_rtf": statistics.median(single),
        "batch256_aggregate_rtf": statistics.median(batch),
        "single_pair_rtf_min_max": [min(single), max(single)],
        "batch256_aggregate_rtf_min_max": [min(batch), max(batch)],
        "repeats": repeats, "single_sim_s": single_s, "batch_sim_s": batch_s, "cpus": os.cpu_count(),
    }
    out["goals_met"] = {k: out[k] >= v for k, v in GOALS.items()}
    return out


def main(args) -> int:
    if getattr(args, "bus", False):
        from .bus_bench import GOALS_MS, measure as measure_bus

        result = measure_bus()
        if args.json:
            print(json.dumps(result))
        else:
            for key, goal in GOALS_MS.items():
                print(f"{key:>20}: {result[key]:.3f} ms (goal < {goal} ms: "
                      f"{'met' if result['goals_met'][key] else 'NOT met'})")
            print(f"{result['samples']} samples, {result['lost']} lost")
        return 0
    result = measure(args.repeats)
    if args.json:
        print(json.dumps(result))
    else:
        for key, goal in GOALS.items():
            lo, hi = result[f"{key}_min_max"]
            print(f"{key:>24}: {result[key]:8.0f}x  (min {lo:.0f}, max {hi:.0f}; goal {goal:.0f}x: "
                  f"{'met' if result['goals_met'][key] else 'NOT met'})")
    return 0
