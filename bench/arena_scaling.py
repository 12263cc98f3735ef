"""What an arena of R robots costs per simulated second (a benchmark, not a test).

One arena (or --arenas of them) of R learners in the pair experiment's 2 m x 2 m arena, started on
the world's grid with random headings and left to wander, meet and dance (no episode resets): per
0.1 s tick the simulated IR, the brains and behaviours (controller.agent.Agents), the pymunk step
and the reward observer judging every pair, with each robot's DA fed back. One process, one core;
the CPU time of each part is summed over the run, and every figure is the median over --repeats
runs, the arena sizes taking turns within each repeat.
Usage: python bench/arena_scaling.py [--robots 2,8,32] [--arenas 1] [--seconds 60] [--repeats 5] [--json]
"""
from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np

from chains.observer import RewardObserver
from chains.pair import PAIR_BRAIN, PAIR_TASK, TICK_S, PairConfig
from controller.agent import Agents
from sim_backend.backend import SimBackend

PARTS = ("ir", "agents", "physics", "observer")


def run_once(robots: int, arenas: int, seconds: float, seed: int) -> dict:
    """Wall seconds of each part of `seconds` simulated seconds, and the dances and crashes judged."""
    config = PairConfig()
    world = SimBackend(n_arenas=arenas, robots_per_arena=robots, arena_size=config.arena_size,
                       arena_seeds=[seed * 1000 + k for k in range(arenas)])
    headings = np.random.default_rng(seed).uniform(-np.pi, np.pi, world.n_robots)
    for i, pose in enumerate(world.poses()):
        world.place(i, (pose[0], pose[1], headings[i]))
    agents = Agents(["learner"] * world.n_robots, range(seed * 1000, seed * 1000 + world.n_robots),
                    brain_params=PAIR_BRAIN, action_params=config.action)
    observer = RewardObserver(arenas, PAIR_TASK, TICK_S, robots_per_arena=robots)
    da = np.zeros(world.n_robots)
    spent = dict.fromkeys(PARTS, 0.0)
    judged_outcomes = 0
    clock = time.process_time          # this process's CPU time: the machine may be busy with others
    for tick in range(round(seconds / TICK_S)):
        t0 = clock()
        raw = world.read_proximity()
        t1 = clock()
        wheels = agents.tick(raw, da)
        t2 = clock()
        world.set_wheel_speeds(wheels)
        world.advance(TICK_S)
        t3 = clock()
        judged = observer.update(round((tick + 1) * TICK_S, 6), world.poses().reshape(arenas, robots, 3))
        da = judged.robot_da.ravel()
        t4 = clock()
        for part, dt in zip(PARTS, (t1 - t0, t2 - t1, t3 - t2, t4 - t3)):
            spent[part] += dt
        judged_outcomes += int(np.count_nonzero(judged.pair_outcome))
    return {"spent": spent, "outcomes": judged_outcomes}


def measure(robots: list, arenas: int, seconds: float, repeats: int) -> list:
    """Each arena size's figures; the sizes take turns within every repeat, so a change in the machine's
    load touches them all alike."""
    runs = {r: [] for r in robots}
    for seed in range(repeats):
        for r in robots:
            runs[r].append(run_once(r, arenas, seconds, seed))
    out = []
    for r in robots:
        per_sim_s = {part: statistics.median(x["spent"][part] for x in runs[r]) / seconds / arenas * 1e3
                     for part in PARTS}
        total = statistics.median(sum(x["spent"].values()) for x in runs[r]) / seconds / arenas * 1e3
        out.append({"robots": r, "arenas": arenas, "ms_per_arena_sim_s": total,
                    "ms_per_robot_sim_s": total / r, "real_time_factor": 1e3 / total,
                    "parts_ms_per_arena_sim_s": per_sim_s,
                    "judged_outcomes_median": statistics.median(x["outcomes"] for x in runs[r])})
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", default="2,8,32", help="robots per arena, comma-separated")
    parser.add_argument("--arenas", type=int, default=1)
    parser.add_argument("--seconds", type=float, default=60.0, help="simulated seconds per run")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    run_once(2, 1, 1.0, 0)                                        # compile every kernel first
    results = measure([int(r) for r in args.robots.split(",")], args.arenas, args.seconds, args.repeats)
    if args.json:
        print(json.dumps(results, indent=2))
        return
    base = results[0]["ms_per_robot_sim_s"]
    print(f"{args.arenas} arena(s), {args.seconds:g} simulated s, median of {args.repeats}")
    print("robots | ms per arena per sim s | x real time | ms per robot per sim s (ratio) | "
          "ir / agents / physics / observer")
    for r in results:
        p = r["parts_ms_per_arena_sim_s"]
        print(f"{r['robots']:6d} | {r['ms_per_arena_sim_s']:22.2f} | {r['real_time_factor']:11.0f} | "
              f"{r['ms_per_robot_sim_s']:8.3f} ({r['ms_per_robot_sim_s'] / base:4.2f}) | "
              + " / ".join(f"{p[part]:.2f}" for part in PARTS))


if __name__ == "__main__":
    main()
