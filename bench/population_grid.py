"""The population experiments of docs/populations.md: N = 4, 10, 20 at fixed density (default 1 m² per
agent), spawn random / replace / edge, without and with two initial R experts, several seeds; one table.

    python bench/population_grid.py [--hours 2] [--seeds 0,1,2] [--agents 4,10,20] [--m2-per-agent 1]
                                    [--lifetime-min 24] [--spawns random,replace,edge] [--experts none,R:2]
                                    [--out table.md]

Each run is `python -m chains run population` in this process (chains.population.run_population).
"""
from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from chains.population import PopulationConfig, run_population  # noqa: E402
from chains.population_metrics import inheritance, population_consensus  # noqa: E402


def one(n, spawn, experts, seed, hours, m2_per_agent=1.0, lifetime_min=24.0):
    side = round(math.sqrt(n * m2_per_agent), 3)
    config = PopulationConfig(n_agents=n, spawn=spawn, experts=experts, duration_s=hours * 3600.0,
                              arena_size=(side, side), lifetime_s=lifetime_min * 60)
    t0 = time.perf_counter()
    pop = run_population(config, seed)
    wall = time.perf_counter() - t0
    t_c, d_c = population_consensus(pop)
    late = [s for s in pop.samples if s["t_s"] > config.duration_s - 3600.0]        # the last hour
    mean = lambda key: statistics.fmean(s[key] for s in late if s[key] is not None) if late else None  # noqa: E731
    dances = sum(1 for *_, k in pop.interactions if k == "dance")
    crashes = sum(1 for *_, k in pop.interactions if k == "crash")
    return {"n": n, "spawn": spawn, "experts": experts, "seed": seed, "speed": config.duration_s / wall,
            "consensus_t_min": None if t_c is None else t_c / 60, "consensus": d_c,
            "R": mean("share_R"), "L": mean("share_L"), "N": mean("share_N"),
            "domains": mean("domains_R") + mean("domains_L") if late else None, "border": mean("border_share"),
            "dances_per_agent_hour": dances * 2 / n / (config.duration_s / 3600),
            "crashes_per_agent_hour": crashes * 2 / n / (config.duration_s / 3600),
            "inheritance": inheritance(pop.agents, config.rolling)["share_as_majority"]}


def fmt(v, digits=2):
    return "–" if v is None else f"{v:.{digits}f}" if isinstance(v, float) else str(v)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--hours", type=float, default=2.0)
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--agents", default="4,10,20")
    ap.add_argument("--out", default=None)
    ap.add_argument("--m2-per-agent", type=float, default=1.0, help="density: arena area per agent")
    ap.add_argument("--lifetime-min", type=float, default=24.0)
    ap.add_argument("--spawns", default="random,replace,edge")
    ap.add_argument("--experts", default="none,R:2")
    args = ap.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    rows = []
    for n in (int(a) for a in args.agents.split(",")):
        for spawn in args.spawns.split(","):
            for experts in ((() if e == "none" else ((e.split(":")[0], int(e.split(":")[1])),))
                            for e in args.experts.split(",")):
                for seed in seeds:
                    rows.append(one(n, spawn, experts, seed, args.hours, args.m2_per_agent, args.lifetime_min))
                    print(rows[-1], flush=True)
    lines = ["| N | spawn | initial experts | seed | consensus (min, dir.) | last hour: R / L / N of adults | domains | border | dances / crashes per agent-hour | inheritance | × real time |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        ex = ",".join(f"{d}:{k}" for d, k in r["experts"]) or "none"
        cons = f"{fmt(r['consensus_t_min'], 1)} {r['consensus'] or ''}".strip()
        lines.append(f"| {r['n']} | {r['spawn']} | {ex} | {r['seed']} | {cons} | {fmt(r['R'])} / {fmt(r['L'])} / {fmt(r['N'])} "
                     f"| {fmt(r['domains'], 1)} | {fmt(r['border'])} | {fmt(r['dances_per_agent_hour'], 1)} / "
                     f"{fmt(r['crashes_per_agent_hour'], 1)} | {fmt(r['inheritance'])} | {r['speed']:.0f} |")
    text = "\n".join(lines)
    print(text)
    if args.out:
        Path(args.out).write_text(text + "\n")


if __name__ == "__main__":
    main()
