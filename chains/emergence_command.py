"""`python -m chains run emergence`: its flags, the options they make (chains.experiments.EmergenceOptions), its
report."""
from __future__ import annotations

from . import flag_types as ft
from .durations import seconds
from .experiments import EmergenceOptions

HELP = "two naive learners discover dancing (thesis §6.1)"
OPTIONS = EmergenceOptions


def add_flags(parser) -> None:
    parser.add_argument("--t-learn", type=seconds, default=EmergenceOptions.t_learn_s,
                        help="interaction time (default 60m)")
    parser.add_argument("--threshold", type=ft.open_fraction, default=EmergenceOptions.threshold,
                        help="discovered when the pair's mean R or L rate over 2 min exceeds this (Fig. 6.3: 0.8)")
    rates_flag(parser, EmergenceOptions.rates)


def rates_flag(parser, default: str) -> None:
    from .emergence import RATES

    parser.add_argument("--rates", choices=list(RATES), default=default,
                        help="an agent's rate after an episode: over its last 10 responses (§4.2.1) or its responses "
                             f"of the last 20 episodes (§6.1.2, Fig. 6.1) (default {default!r})")


def options(args, brain) -> EmergenceOptions:
    return EmergenceOptions(runs=args.runs, seed=args.seed, t_learn_s=args.t_learn, threshold=args.threshold,
                            rates=args.rates, t_reset_s=args.t_reset, da_reward=args.da_reward,
                            da_punish=args.da_punish, brain=brain, workers=args.workers, dask=args.dask, bus=args.bus)


def report(summary: dict) -> str:
    fmt = lambda s: "-" if s is None else f"{s / 60:.1f} min"  # noqa: E731
    return (f"emergence: {summary['discovered']}/{len(summary['pairs'])} pairs discovered dancing; first "
            f"{fmt(summary['first_s'])}, median {fmt(summary['median_s'])}, last {fmt(summary['last_s'])}; "
            f"directions R {summary['directions']['R']} / L {summary['directions']['L']}")
