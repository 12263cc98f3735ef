"""How the simulation's cost per arena grows with the batch (a benchmark, not a test).

Two measurements, each a median over repeats taken in one run:
- physics: World.step alone (pymunk, all arenas' robots driving and turning), microseconds per arena-step;
- pairs: run_pairs (physics, IR, brains, behaviours, observer), wall milliseconds per simulated pair-minute.
Usage: python bench/world_scaling.py [--arenas 1,16,...] [--pairs 64,...] [--json]
"""
from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np

from chains.pair import PairConfig, run_pairs
from sim_backend.world import ARENAS_PER_SPACE, World


def physics_us_per_arena(n_arenas: int, repeats: int = 5) -> float:
    world = World(n_arenas=n_arenas, robots_per_arena=2, arena_size=(2.0, 2.0))
    world.commands[:, 0] = 0.1
    world.commands[:, 1] = np.random.default_rng(0).uniform(-1.0, 1.0, world.n_robots)
    world.advance(1.0)
    steps = max(20, 20_000 // n_arenas)
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(steps):
            world.step()
        samples.append((time.perf_counter() - t0) / steps / n_arenas * 1e6)
    return statistics.median(samples)


def pairs_ms_per_pair_minute(n_pairs: int, sim_s: float = 60.0, repeats: int = 3) -> float:
    seeds, experts = list(range(n_pairs)), ["R" if i % 2 == 0 else "L" for i in range(n_pairs)]
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        run_pairs(seeds, experts, PairConfig(t_learn_s=sim_s))
        samples.append((time.perf_counter() - t0) * 1e3 / (n_pairs * sim_s / 60.0))
    return statistics.median(samples)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--arenas", default="1,16,64,128,512,1024,2048,4096")
    parser.add_argument("--pairs", default="64,256,1024")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    pairs_ms_per_pair_minute(2, sim_s=3.0, repeats=1)           # numba cache / JIT warm-up
    result = {"arenas_per_space": ARENAS_PER_SPACE,
              "physics_us_per_arena_step": {n: physics_us_per_arena(int(n)) for n in args.arenas.split(",")},
              "pairs_ms_per_pair_minute": {n: pairs_ms_per_pair_minute(int(n)) for n in args.pairs.split(",")}}
    if args.json:
        print(json.dumps(result))
        return
    print(f"arenas per pymunk Space: {ARENAS_PER_SPACE}")
    for n, us in result["physics_us_per_arena_step"].items():
        print(f"physics {int(n):5d} arenas: {us:6.2f} us per arena-step")
    for n, ms in result["pairs_ms_per_pair_minute"].items():
        print(f"pairs   {int(n):5d} pairs : {ms:6.2f} ms per simulated pair-minute")


if __name__ == "__main__":
    main()
