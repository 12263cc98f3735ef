"""`python -m chains run chain` and `run long-chain`: their flags, the options they make
(chains.experiments.ChainOptions, LongChainOptions), their report."""
from __future__ import annotations

from . import flag_types as ft
from .durations import seconds
from .experiments import ChainOptions, LongChainOptions

HELP = {"chain": "transmission chains (thesis Chapter 5)", "long-chain": "long chains without an expert (thesis §6.2)"}
OPTIONS = {"chain": ChainOptions, "long-chain": LongChainOptions}


def add_flags(parser, experiment: str) -> None:
    defaults = OPTIONS[experiment]
    parser.add_argument("--generations", type=ft.generation_count, default=defaults.generations,
                        help="generations per chain, counted as the thesis does: agents A0..A(N-1), "
                             "so N - 1 learners (default %(default)s)")
    parser.add_argument("--t-learn", type=seconds, default=defaults.t_learn_s, help="learning time per generation")
    if experiment == "chain":
        parser.add_argument("--no-expert", action="store_true", help="agent 0 is a naive learner, not an expert")
        parser.add_argument("--initial", choices=("R", "L", "both"), default=defaults.initial,
                            help="the expert's direction (default both: half R, half L)")
    else:
        parser.set_defaults(no_expert=defaults.no_expert, initial=defaults.initial)


def options(args, brain) -> ChainOptions:
    return OPTIONS[args.experiment](
        runs=args.runs, seed=args.seed, generations=args.generations, t_learn_s=args.t_learn,
        no_expert=args.no_expert, initial=args.initial, t_reset_s=args.t_reset, da_reward=args.da_reward,
        da_punish=args.da_punish, brain=brain, workers=args.workers, dask=args.dask, bus=args.bus, lab=args.lab,
        clock_scale=args.clock_scale, zenoh_clients=args.zenoh_clients)


def report(summary: dict) -> str:
    lines = [f"warning: {w}" for w in summary.get("warnings", [])]
    fr = summary["fail_rate_by_generation"]
    if fr:
        lines.append("chain fail rate by generation: " + " ".join(f"{x:.2f}" for x in fr))
    for c in summary["chains"]:
        lines.append(f"  chain {c['seed']} (initial {c['initial'] or 'none'}): emerged at generation "
                     f"{c['emerged_generation']}, {c['breakdowns']} breakdown(s); rates of R by generation "
                     + " ".join(f"{a['rates']['R']:.2f}" if a['rates']['R'] is not None else "-" for a in c["agents"]))
    return "\n".join(lines)
