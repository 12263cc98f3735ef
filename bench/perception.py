"""What perception between two e-pucks costs pair learning, in the in-process simulator.

    python bench/perception.py                          # 10 pairs x 10 min, seed sets 0, 100, 200
    python bench/perception.py --runs 10 --reflectance 1.0,0.2 --seeds 0,100,200

The simulator's IR sees the other robot as it sees a wall unless told otherwise
(``SimBackend(robot_reflectance=...)``, sim_backend.ir.REFLECTANCE): 1.0 is that (a robot in
a reflective skirt, or the ``tracker`` perception, which computes the IR from poses with this
same geometry), 0.2 is a bare e-puck's clear shell. Each reflectance runs the same pairs as
``python -m chains run pair --runs N --t-learn 10m --seed S`` (experts half R, half L). Evidence
for docs/reproduction.md, "Perception between e-pucks". A script, not a test.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from chains.pair import PairConfig, run_pairs  # noqa: E402
from chains.results import directions  # noqa: E402
from sim_backend.backend import SimBackend  # noqa: E402


def measure(seeds, reflectance: float, t_learn_s: float) -> dict:
    config = PairConfig(t_learn_s=t_learn_s)
    world = SimBackend(n_arenas=len(seeds), robots_per_arena=2, arena_size=config.arena_size,
                       arena_seeds=list(seeds), robot_reflectance=reflectance)
    runs, _ = run_pairs(seeds, directions("both", len(seeds)), config, world=world)
    success = [r.final_success for r in runs if r.final_success is not None]
    kinds = [k for r in runs for _, _, k, _ in r.outcomes]
    return {"reflectance": reflectance, "seeds": f"{seeds[0]}-{seeds[-1]}", "mean": float(np.mean(success)),
            "sd": float(np.std(success)), "dances": kinds.count("dance"), "crashes": kinds.count("crash")}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=10)
    ap.add_argument("--t-learn-s", type=float, default=600.0)
    ap.add_argument("--seeds", default="0,100,200", help="first seed of each set")
    ap.add_argument("--reflectance", default="1.0,0.2")
    args = ap.parse_args()
    print("| robot reflectance | seeds | mean final success | sd | dance ticks | crashes |")
    print("|---|---|---|---|---|---|")
    for r in (float(v) for v in args.reflectance.split(",")):
        for first in (int(v) for v in args.seeds.split(",")):
            m = measure([first + i for i in range(args.runs)], r, args.t_learn_s)
            print(f"| {r:g} | {m['seeds']} | {m['mean']:.2f} | {m['sd']:.2f} | {m['dances']:,} | {m['crashes']:,} |",
                  flush=True)


if __name__ == "__main__":
    main()
