"""Evidence for the open constants of docs/model.md: the vat experiment under each choice.

    python bench/calibrate_vat.py            # the table of docs/model.md (a few minutes)
    python bench/calibrate_vat.py --runs 20  # quicker, noisier

For each candidate setting it runs the vat (rewarding R) over --runs seeds and
the non-learning vat over the same seeds, and prints: how many runs reached
w_max in 10 minutes and the median time, how many ended at 100% R in the last
minute, the non-learning null-response rate, and mean final weights.
"""
from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from chains.vat import VatConfig, response_rates, run_vat  # noqa: E402
from controller.params import BrainParams  # noqa: E402

CANDIDATES = [
    # (label, changes to the defaults)
    ("chosen: signal noise, dy per 25 ms, impulse DA", {}),
    ("dy per second (dy/dt)", {"dy_time_unit_s": 1.0}),
    ("dy per Euler step (10 ms)", {"dy_time_unit_s": 0.01}),
    ("dy per 20 ms", {"dy_time_unit_s": 0.02}),
    ("dy per 30 ms", {"dy_time_unit_s": 0.03}),
    ("dy per tau (100 ms)", {"dy_time_unit_s": 0.1}),
    ("DA held one tick (0.1 s)", {"da_shape": "tick"}),
    ("DA held one tick, dy per second", {"da_shape": "tick", "dy_time_unit_s": 1.0}),
    ("fixed noise, reference power 1 (0 dBW)", {"noise_reference": "fixed", "noise_reference_power": 1.0}),
    ("fixed noise, reference power 100 (stimulus I=10)", {"noise_reference": "fixed", "noise_reference_power": 100.0}),
    ("signal noise measured through the initial weights (opt-in)", {"noise_signal_weights": "initial"}),
]


def measure(changes: dict, seeds) -> dict:
    params = BrainParams().replace(**changes)
    runs, brain = run_vat(seeds, ["R"] * len(seeds), VatConfig(minutes=10), params)
    frozen, _ = run_vat(seeds, ["R"] * len(seeds), VatConfig(minutes=10, learning=False), params)
    t = [r.t_wmax_s / 60 for r in runs if r.t_wmax_s is not None]
    last = [response_rates(r.responses, 540, 600)["R"] for r in runs]
    w = brain.state.w
    return {
        "reached": len(t), "median_t": statistics.median(t) if t else float("nan"),
        "full_R": sum(x == 1.0 for x in last), "mean_last_R": statistics.fmean(last),
        "null_frozen": statistics.fmean(response_rates(r.responses, 0, 600)["N"] for r in frozen),
        "w12": w[:, 0, 1].mean(), "w13": w[:, 0, 2].mean(), "w24": w[:, 1, 3].mean(), "w23": w[:, 1, 2].mean(),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=int, default=50)
    args = parser.parse_args()
    seeds = range(1000, 1000 + args.runs)
    print("| setting | reached w_max | median t_wmax (min) | 100% R last min | mean R last min "
          "| null rate, no learning | w12 | w13 | w24 | w23 |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for label, changes in CANDIDATES:
        m = measure(changes, seeds)
        print(f"| {label} | {m['reached']}/{args.runs} | {m['median_t']:.1f} | {m['full_R']}/{args.runs} "
              f"| {m['mean_last_R']:.2f} | {m['null_frozen']:.3f} | {m['w12']:.1f} | {m['w13']:.1f} "
              f"| {m['w24']:.1f} | {m['w23']:.1f} |", flush=True)


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
