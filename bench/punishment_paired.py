"""Fig. 6.3, paired: do stronger punishment and lower reward slow emergence, pair by pair?

    python bench/punishment_paired.py --pairs 100 --seed 2000 --workers 2

Every reward condition runs the same seeds, so pair k of one condition and pair k of another start
from the same world, the same agents and the same noise keys. For two conditions that differ only in
DA_p (or only in DA_r), each seed gives one comparison: discovered later (at 80%, the Fig. 6.3 rule) under
the stronger punishment (the lower reward), earlier, or at the same episode end (a pair that never discovers
counts as later than any that does). Printed: medians per condition and, for each punishment and reward step,
the counts later / earlier / tied with a two-sided sign-test p value.
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import statistics
import sys
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from chains.emergence import run_emergence  # noqa: E402
from chains.pair import PAIR_TASK, PairConfig  # noqa: E402
from chains.stats import sign_test  # noqa: E402

CONDITIONS = [(1.0, 0.0), (1.0, -0.5), (1.0, -1.0), (1.0, -2.0), (0.5, -0.5), (0.5, -1.0)]
STEPS = [((1.0, 0.0), (1.0, -0.5)), ((1.0, -0.5), (1.0, -1.0)), ((1.0, -1.0), (1.0, -2.0)),
         ((1.0, 0.0), (1.0, -2.0)), ((0.5, -0.5), (0.5, -1.0))]
REWARD_STEPS = [((1.0, -0.5), (0.5, -0.5)), ((1.0, -1.0), (0.5, -1.0))]    # Fig. 6.3's "lower reward" orderings


def discovery_times(condition, seeds) -> list[float]:
    reward, punish = condition
    config = PairConfig(t_learn_s=3600.0, task=dataclasses.replace(PAIR_TASK, da_reward=reward, da_punish=punish))
    return [math.inf if d.discovered_s is None else d.discovered_s for d in run_emergence(seeds, config, threshold=0.8)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--pairs", type=int, default=100)
    parser.add_argument("--seed", type=int, default=2000)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    seeds = list(range(args.seed, args.seed + args.pairs))
    with ProcessPoolExecutor(args.workers, mp_context=get_context("spawn")) as pool:
        times = dict(zip(CONDITIONS, pool.map(discovery_times, CONDITIONS, [seeds] * len(CONDITIONS))))
    print("| DA_r, DA_p | discovered | median (min) |\n|---|---|---|")
    for c, t in times.items():
        med = statistics.median(t)
        print(f"| {c[0]:g}, {c[1]:g} | {sum(math.isfinite(x) for x in t)}/{len(t)} | "
              f"{'> 60' if math.isinf(med) else f'{med / 60:.1f}'} |")
    print("\n| weaker → stronger punishment, or higher → lower reward | later | earlier | same episode | sign test p |"
          "\n|---|---|---|---|---|")
    for weak, strong in STEPS + REWARD_STEPS:
        pairs = list(zip(times[weak], times[strong]))
        later = sum(b > a for a, b in pairs)
        earlier = sum(b < a for a, b in pairs)
        print(f"| ({weak[0]:g}, {weak[1]:g}) → ({strong[0]:g}, {strong[1]:g}) | {later} | {earlier} | "
              f"{len(pairs) - later - earlier} | {sign_test(later, earlier):.3g} |")


if __name__ == "__main__":
    main()
