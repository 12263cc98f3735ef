"""`python -m chains run population`: its flags, the options they make (chains.experiments.PopulationOptions),
its report."""
from __future__ import annotations

import argparse

from . import flag_types as ft
from .durations import seconds
from .experiments import PopulationOptions
from .population import SPAWNS

HELP = "many learners in one arena (thesis §7.7.2; docs/populations.md)"
OPTIONS = PopulationOptions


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


def add_flags(parser) -> None:
    d = PopulationOptions
    parser.add_argument("--agents", type=ft.positive_int, default=d.agents, help="agents in the arena (default %(default)s)")
    parser.add_argument("--arena-size", type=arena_size, default=None, metavar="W[xH]",
                        help="arena in metres (default: 1 m² per agent, square)")
    parser.add_argument("--lifetime", type=seconds, default=d.lifetime_s,
                        help="each agent's lifetime (default 24m = 2 t_learn)")
    parser.add_argument("--hours", type=ft.positive_float, default=d.hours, help="simulated hours (default %(default)g)")
    parser.add_argument("--spawn", choices=SPAWNS, default=d.spawn,
                        help="where a newcomer is placed: a random spot, the old agent's place (replace), near a wall (edge)")
    parser.add_argument("--experts", type=experts, default=(), metavar="R:k,L:k",
                        help="the first agents are rule-based experts (they die and are replaced like the others)")
    parser.add_argument("--sample", type=seconds, default=d.sample_s, help="sample the population every (default 30s)")
    parser.add_argument("--no-render", dest="render", action="store_false", help="skip the figures and the animation")


def options(args, brain) -> PopulationOptions:
    return PopulationOptions(agents=args.agents, seed=args.seed, hours=args.hours, lifetime_s=args.lifetime,
                             spawn=args.spawn, arena_size=args.arena_size, experts=args.experts,
                             sample_s=args.sample, render=args.render, brain=brain, bus=args.bus, lab=args.lab,
                             clock_scale=args.clock_scale, zenoh_clients=args.zenoh_clients)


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
