"""Two agents under the population rules (no resets: natural decoupling, wandering) against the
isolated pairs (reset every 15 s, facing each other): an R or L expert and a learner, t_learn each.

    python bench/population_pairs.py [--runs 20] [--t-learn 12] [--arena 2]

Success, as for the pairs (chains.pair.finish_runs): the learner's share of responses equal to the
expert's among its last 10, averaged over the last 2 minutes (sampled every 15 s); with the number of
interactions (dances + crashes) each learner had.
"""
from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
from scipy import stats  # noqa: E402

from chains.pair import PairConfig, run_pairs, success_series  # noqa: E402
from chains.population import PopulationConfig, run_population  # noqa: E402


def population_success(seed, expert, t_learn_s, arena):
    config = PopulationConfig(n_agents=2, arena_size=(arena, arena), lifetime_s=10 * t_learn_s, duration_s=t_learn_s,
                              experts=((expert, 1),), sample_s=15.0)
    pop = run_population(config, seed)
    learner = pop.agents[1]
    ends = [t for t in np.arange(15.0, t_learn_s + 1e-9, 15.0)]
    series = success_series([(t, 0, x) for t, x in learner.responses], expert, ends, 10)
    tail = [s for t, s in series if t > t_learn_s - 120 and s is not None]
    return (float(np.mean(tail)) if tail else None), len(pop.interactions)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--t-learn", type=float, default=12.0, help="minutes")
    ap.add_argument("--arena", type=float, default=2.0, help="square arena side of the population runs, m")
    args = ap.parse_args()
    t = args.t_learn * 60
    seeds = list(range(args.runs))
    experts = ["R" if s % 2 == 0 else "L" for s in seeds]
    runs, _ = run_pairs(seeds, experts, PairConfig(t_learn_s=t))
    pairs = [r.final_success for r in runs]
    pair_meetings = [len({ep for ep, _ in r.meetings}) for r in runs]
    pop = [population_success(s, e, t, args.arena) for s, e in zip(seeds, experts)]
    pop_success = [p for p, _ in pop if p is not None]
    print(f"isolated pairs ({args.runs}, {args.t_learn:g} min): final success mean {statistics.fmean(pairs):.2f} "
          f"sd {statistics.stdev(pairs):.2f}; episodes with a meeting {statistics.fmean(pair_meetings):.0f}")
    print(f"two-agent population ({len(pop_success)} with responses, arena {args.arena:g} m): final success mean "
          f"{statistics.fmean(pop_success):.2f} sd {statistics.stdev(pop_success):.2f}; interactions "
          f"{statistics.fmean(n for _, n in pop):.0f} per run")
    test = stats.mannwhitneyu(pairs, pop_success)
    print(f"Mann-Whitney U p = {test.pvalue:.3g}")


if __name__ == "__main__":
    main()
