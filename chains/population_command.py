"""`python -m chains run population`: many learners in one arena (thesis §7.7.2), summary, CSVs, figures."""
from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from controller.params import BrainParams

from . import flag_types as ft
from . import results
from .durations import seconds
from .pair import PAIR_BRAIN
from .population import SPAWNS, PopulationConfig, run_population
from .population_metrics import inheritance, population_consensus
from .progress import progress_bar

BASE_BRAIN = PAIR_BRAIN      # --set changes these


def arena_size(text: str) -> tuple[float, float]:
    """``W`` or ``WxH`` in metres."""
    parts = text.lower().split("x")
    try:
        values = [ft.positive_float(p) for p in parts]
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"expected W or WxH in metres (e.g. 3 or 4x2.5), got {text!r}") from None
    if len(values) not in (1, 2):
        raise argparse.ArgumentTypeError(f"expected W or WxH in metres, got {text!r}")
    return (values[0], values[-1])


def experts(text: str) -> tuple:
    """``R:k,L:k``: initial rule-based experts."""
    out = {}
    for item in filter(None, text.split(",")):
        direction, _, count = item.partition(":")
        if direction not in ("R", "L") or not count.isdigit():
            raise argparse.ArgumentTypeError(f"expected R:k,L:k (e.g. R:2 or R:1,L:1), got {text!r}")
        out[direction] = out.get(direction, 0) + int(count)
    return tuple(sorted(out.items()))


def add_arguments(parser) -> None:
    parser.add_argument("--agents", type=ft.positive_int, default=10, help="agents in the arena (default 10)")
    parser.add_argument("--arena-size", type=arena_size, default=None, metavar="W[xH]",
                        help="arena in metres (default: 1 m² per agent, square)")
    parser.add_argument("--lifetime", type=seconds, default=24 * 60.0, help="each agent's lifetime (default 24m = 2 t_learn)")
    parser.add_argument("--hours", type=ft.positive_float, default=1.0, help="simulated hours (default 1)")
    parser.add_argument("--spawn", choices=SPAWNS, default="random",
                        help="where a newcomer is placed: random spot, the old agent's place (replace), near a wall (edge)")
    parser.add_argument("--experts", type=experts, default=(), metavar="R:k,L:k",
                        help="the first agents are rule-based experts (they die and are replaced like the others)")
    parser.add_argument("--sample", type=seconds, default=30.0, help="sample the population every (default 30s)")
    parser.add_argument("--seed", type=ft.seed, default=0, help="seed")
    parser.add_argument("--out", required=True, type=ft.non_empty_path, help="output directory")
    parser.add_argument("--set", action="append", type=ft.assignment, default=[], metavar="NAME=VALUE",
                        help="override a brain parameter")
    parser.add_argument("--no-render", dest="render", action="store_false", help="skip the figures and the animation")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def config_of(args) -> PopulationConfig:
    duration = round(args.hours * 3600.0, 1)
    try:
        return PopulationConfig(n_agents=args.agents, arena_size=args.arena_size, lifetime_s=args.lifetime,
                                duration_s=duration, spawn=args.spawn, experts=args.experts, sample_s=args.sample)
    except ValueError as exc:
        raise SystemExit(f"error: {exc}") from None


def summarise(pop, params: BrainParams) -> dict:
    config = pop.config
    t_consensus, direction = population_consensus(pop)
    lived = [a for a in pop.agents if a.died_s is not None]
    last = pop.samples[-1] if pop.samples else {}
    return {
        "experiment": "population",
        "command": results.command_line(),
        "seed": pop.seed,
        "config": {"experiment": {**dataclasses.asdict(config), "arena_size": list(config.arena)},
                   "brain": params.to_dict()},
        "versions": results.versions(),
        "aggregate": {
            "agents_lived": len(pop.agents),
            "agents_died": len(lived),
            "dances": sum(1 for *_, kind in pop.interactions if kind == "dance"),
            "crashes": sum(1 for *_, kind in pop.interactions if kind == "crash"),
            "wall_ticks": sum(a.wall_ticks for a in pop.agents),
            "consensus_t_s": t_consensus,
            "consensus_direction": direction,
            "final_shares": {d: last.get(f"share_{d}") for d in "RLN"},
            "final_domains": {d: last.get(f"domains_{d}") for d in "RL"},
            "inheritance": inheritance(pop.agents, config.rolling),
        },
        "files": {"agents": "agents.csv", "samples": "samples.csv", "snapshots": "snapshots.csv",
                  "interactions": "interactions.csv", "final_states": "final_states.npz",
                  "figures": ["shares.png", "map.png", "population.gif"]},
    }


def run(args, params: BrainParams) -> dict:
    out = Path(args.out)
    config = config_of(args)
    n_ticks = round(config.duration_s / 0.1)
    with progress_bar(n_ticks, f"population x{config.n_agents}", enabled=not args.no_progress) as update:
        pop = run_population(config, args.seed, params, progress=update)
    return write(pop, out, params, render=args.render)


def write(pop, out: Path, params: BrainParams, render: bool = True) -> dict:
    """The run folder of a population: CSVs, final states, figures, summary.json (returned)."""
    from controller import state_io
    from controller.network import dancer_network

    summary = summarise(pop, params)
    rolling = pop.config.rolling
    results.write_csv(out / "agents.csv", ["agent", "slot", "kind", "seed", "born_s", "died_s", "responses", "preference",
                                           "R", "L", "N", "dance_ticks", "crashes", "wall_ticks", "majority_at_birth"],
                      ([a.agent, a.slot, a.kind, a.seed, a.born_s, a.died_s, len(a.responses), a.preference(rolling),
                        *(sum(x == d for _, x in a.responses) for d in "RLN"), a.dance_ticks, a.crashes,
                        a.wall_ticks, a.majority_at_birth] for a in pop.agents))
    keys = list(pop.samples[0]) if pop.samples else ["t_s"]
    results.write_csv(out / "samples.csv", keys, ([s[k] for k in keys] for s in pop.samples))
    results.write_csv(out / "snapshots.csv", ["t_s", "slot", "agent", "x_m", "y_m", "heading_rad", "age_s", "preference"],
                      pop.snapshots)
    results.write_csv(out / "interactions.csv", ["t_s", "agent_i", "agent_j", "kind"], pop.interactions)
    if pop.final_state is not None:
        state_io.save(out / "final_states.npz", pop.final_state, dancer_network(), params,
                      meta={"experiment": "population", "seed": pop.seed})
    else:
        summary["files"].pop("final_states")
    if render:
        from .population_figures import animation, map_figure, shares_figure
        shares_figure(pop, out / "shares.png")
        map_figure(pop, out / "map.png")
        animation(pop, out / "population.gif")
    else:
        summary["files"].pop("figures")
    results.write_json(out / "summary.json", summary)
    return summary


def report(summary: dict) -> str:
    agg = summary["aggregate"]
    shares = agg["final_shares"]
    fmt = lambda v: "-" if v is None else f"{v:.2f}"  # noqa: E731
    t = agg["consensus_t_s"]
    return "\n".join([
        f"population: {summary['config']['experiment']['n_agents']} agents, {agg['agents_lived']} lived "
        f"({agg['agents_died']} died); {agg['dances']} dances, {agg['crashes']} crashes",
        f"  adults' final preferences: R {fmt(shares['R'])} L {fmt(shares['L'])} N {fmt(shares['N'])}; "
        + (f"consensus on {agg['consensus_direction']} at {t / 60:.1f} min" if t is not None else "no consensus (90 %)"),
    ])
