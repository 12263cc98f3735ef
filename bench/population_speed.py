"""How fast a population runs, by its size: simulated seconds per wall second (× real time), one process.

    python bench/population_speed.py [--agents 4,10,20,40] [--minutes 10] [--repeats 3]

Medians of the repeats (numba compiled before timing); the arena keeps 1 m² per agent. Beside the wall-clock
speed, the speed per second of this process's CPU time (time.process_time): on a shared machine the wall
clock counts the time other processes hold the core, the CPU time does not (caches and memory bandwidth
are still shared), so the second is the closer to what one free core gives. The load average is printed.
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from chains.population import PopulationConfig, run_population  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--agents", default="4,10,20,40")
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    run_population(PopulationConfig(n_agents=4, duration_s=10.0), 0)           # compile
    print(f"load average before: {' '.join(f'{x:.1f}' for x in os.getloadavg())}")
    print("| agents | × real time, wall clock (median) | × real time, CPU time (median) | runs | µs of CPU per agent-tick |")
    print("|---|---|---|---|---|")
    for n in (int(a) for a in args.agents.split(",")):
        config = PopulationConfig(n_agents=n, duration_s=args.minutes * 60)
        walls, cpus = [], []
        for r in range(args.repeats):
            t0, c0 = time.perf_counter(), time.process_time()
            run_population(config, r)
            walls.append(time.perf_counter() - t0)
            cpus.append(time.process_time() - c0)
        wall, cpu = statistics.median(walls), statistics.median(cpus)
        per = cpu / (config.duration_s / 0.1) / n * 1e6
        print(f"| {n} | {config.duration_s / wall:.0f} | {config.duration_s / cpu:.0f} | {args.repeats} | {per:.1f} |",
              flush=True)
    print(f"load average after: {' '.join(f'{x:.1f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
