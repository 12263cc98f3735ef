"""The population experiments of docs/populations.md: N = 4, 10, 20 at fixed density (default 1 m² per
agent), spawn random / replace / edge, without and with two initial R experts, several seeds; one table.

    python bench/population_grid.py [--hours 2] [--seeds 0,1,2] [--agents 4,10,20] [--m2-per-agent 1]
                                    [--lifetime-min 24] [--spawns random,replace,edge] [--experts none,R:2]
                                    [--out table.md] [--jsonl runs.jsonl]

Each run is `python -m chains run population` in this process (chains.population.run_population).
With --jsonl every run is appended as one JSON line as soon as it ends (its row, the samples' shares and
the dead agents' inheritance pairs; bench/population_report.py reads it), and runs already in the file
are not run again (a stopped grid resumes).
"""
from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from chains.population import PopulationConfig, run_population  # noqa: E402
from chains.population_metrics import inheritance, population_consensus  # noqa: E402


def learning_interactions(pop) -> list[list[int]]:
    """[dances, crashes] of every agent that lived a whole lifetime inside the run, over its first half
    (its t_learn: what a learner of the thesis's chains gets from its teacher)."""
    life, out = pop.config.lifetime_s, []
    for a in pop.agents:
        if a.born_s >= 0 and a.died_s is not None:
            end = a.born_s + life / 2
            mine = [k for t, i, j, k in pop.interactions if a.agent in (i, j) and a.born_s < t <= end]
            out.append([mine.count("dance"), mine.count("crash")])
    return out


def one(n, spawn, experts, seed, hours, m2_per_agent=1.0, lifetime_min=24.0):
    side = round(math.sqrt(n * m2_per_agent), 3)
    config = PopulationConfig(n_agents=n, spawn=spawn, experts=experts, duration_s=hours * 3600.0,
                              arena_size=(side, side), lifetime_s=lifetime_min * 60)
    t0 = time.perf_counter()
    pop = run_population(config, seed)
    wall = time.perf_counter() - t0
    t_c, d_c = population_consensus(pop)
    late = [s for s in pop.samples if s["t_s"] > config.duration_s - 3600.0]        # the last hour

    def mean(key):
        values = [s[key] for s in late if s[key] is not None]
        return statistics.fmean(values) if values else None
    dances = sum(1 for *_, k in pop.interactions if k == "dance")
    crashes = sum(1 for *_, k in pop.interactions if k == "crash")
    return {"n": n, "spawn": spawn, "experts": [list(e) for e in experts], "seed": seed, "hours": hours,
            "m2_per_agent": m2_per_agent, "lifetime_min": lifetime_min, "speed": config.duration_s / wall,
            "consensus_t_min": None if t_c is None else t_c / 60, "consensus": d_c,
            "R": mean("share_R"), "L": mean("share_L"), "N": mean("share_N"),
            "domains": mean("domains_R") + mean("domains_L") if late else None, "border": mean("border_share"),
            "dances_per_agent_hour": dances * 2 / n / (config.duration_s / 3600),
            "crashes_per_agent_hour": crashes * 2 / n / (config.duration_s / 3600),
            "inheritance": inheritance(pop.agents, config.rolling)["share_as_majority"],
            # raw material of bench/population_report.py
            "samples": [[s["t_s"], s["adults"], s["share_R"], s["share_L"], s["share_N"], s["border_share"],
                         s["domains_R"], s["domains_L"], s["largest_domain"]] for s in pop.samples],
            "inherit": [[a.preference(config.rolling), a.majority_at_birth, a.born_s, a.died_s]
                        for a in pop.agents if a.died_s is not None],
            "learning_interactions": learning_interactions(pop),
            "snapshots": snapshot_rows(pop)}


def snapshot_rows(pop) -> list:
    """Every sample's agents: [t_s, agent ids by slot, preferences by slot ("R", "L", "N", "-" none), adult by
    slot ("1" / "0"), x by slot (mm), y by slot (mm)]."""
    n, out = pop.config.n_agents, []
    snaps = pop.snapshots
    for i in range(0, len(snaps), n):
        rows = snaps[i:i + n]
        out.append([rows[0][0], [r[2] for r in rows], "".join(r[7] or "-" for r in rows),
                    "".join("1" if r[8] else "0" for r in rows), [round(r[3] * 1000) for r in rows],
                    [round(r[4] * 1000) for r in rows]])
    return out


def key(r) -> tuple:
    return (r["n"], r["spawn"], tuple(tuple(e) for e in r["experts"]), r["seed"], r["hours"], r["m2_per_agent"],
            r["lifetime_min"])


def read_jsonl(path) -> list[dict]:
    p = Path(path)
    return [json.loads(line) for line in p.read_text().splitlines() if line.strip()] if p.exists() else []


def fmt(v, digits=2):
    return "–" if v is None else f"{v:.{digits}f}" if isinstance(v, float) else str(v)


def table(rows) -> str:
    lines = ["| N | spawn | initial experts | seed | consensus (min, dir.) | last hour: R / L / N of adults | domains | border | dances / crashes per agent-hour | inheritance | × real time |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        ex = ",".join(f"{d}:{k}" for d, k in r["experts"]) or "none"
        cons = f"{fmt(r['consensus_t_min'], 1)} {r['consensus'] or ''}".strip()
        lines.append(f"| {r['n']} | {r['spawn']} | {ex} | {r['seed']} | {cons} | {fmt(r['R'])} / {fmt(r['L'])} / {fmt(r['N'])} "
                     f"| {fmt(r['domains'], 1)} | {fmt(r['border'])} | {fmt(r['dances_per_agent_hour'], 1)} / "
                     f"{fmt(r['crashes_per_agent_hour'], 1)} | {fmt(r['inheritance'])} | {r['speed']:.0f} |")
    return "\n".join(lines)


def parse_experts(text: str) -> tuple:
    if text == "none":
        return ()
    direction, k = text.split(":")
    return ((direction, int(k)),)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--hours", type=float, default=2.0)
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--agents", default="4,10,20")
    ap.add_argument("--out", default=None)
    ap.add_argument("--jsonl", default=None, help="append every run here as a JSON line; skip runs already in it")
    ap.add_argument("--m2-per-agent", type=float, default=1.0, help="density: arena area per agent")
    ap.add_argument("--lifetime-min", type=float, default=24.0)
    ap.add_argument("--spawns", default="random,replace,edge")
    ap.add_argument("--experts", default="none,R:2")
    args = ap.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    done = {key(r): r for r in read_jsonl(args.jsonl)} if args.jsonl else {}
    rows = []
    for n in (int(a) for a in args.agents.split(",")):
        for spawn in args.spawns.split(","):
            for experts in (parse_experts(e) for e in args.experts.split(",")):
                for seed in seeds:
                    k = (n, spawn, experts, seed, args.hours, args.m2_per_agent, args.lifetime_min)
                    if k in done:
                        rows.append(done[k])
                        continue
                    rows.append(one(n, spawn, experts, seed, args.hours, args.m2_per_agent, args.lifetime_min))
                    if args.jsonl:
                        with open(args.jsonl, "a") as f:
                            f.write(json.dumps(rows[-1]) + "\n")
                    brief = {k: v for k, v in rows[-1].items() if k not in ("samples", "inherit", "learning_interactions", "snapshots")}
                    print(brief, flush=True)
    text = table(rows)
    print(text)
    if args.out:
        Path(args.out).write_text(text + "\n")


if __name__ == "__main__":
    main()
