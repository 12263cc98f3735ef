"""`python -m chains run pair`: its flags, the options they make (chains.experiments.PairOptions), its report."""
from __future__ import annotations

from .durations import label, seconds, seconds_list
from .experiments import PairOptions

HELP = "isolated learner-expert pairs (thesis §4.2)"
OPTIONS = PairOptions


def add_flags(parser) -> None:
    parser.add_argument("--t-learn", type=seconds_list, default=list(PairOptions.t_learn_s),
                        help="learning time(s), e.g. 12m or 5m,7m,10m,12m (default 12m)")
    parser.add_argument("--expert", choices=("R", "L", "both"), default=PairOptions.expert,
                        help="expert direction (default both: half R, half L)")
    parser.add_argument("--no-learning", action="store_true", help="freeze the learner's weights (baseline)")
    parser.add_argument("--repeat-dance", type=seconds, default=None, metavar="DURATION",
                        help="judge a continuing dance again every DURATION (default: once per interaction, its DA latched)")
    parser.add_argument("--no-render", dest="render", action="store_false", help="skip the episode GIF/PNG renderings")


def options(args, brain) -> PairOptions:
    return PairOptions(runs=args.runs, seed=args.seed, t_learn_s=tuple(args.t_learn), expert=args.expert,
                       learning=not args.no_learning, t_reset_s=args.t_reset, da_reward=args.da_reward,
                       da_punish=args.da_punish, repeat_dance_s=args.repeat_dance, render=args.render, brain=brain,
                       workers=args.workers, dask=args.dask, bus=args.bus, lab=args.lab, clock_scale=args.clock_scale,
                       zenoh_clients=args.zenoh_clients)


def report(summary: dict) -> str:
    conds = summary.get("conditions", [summary])
    lines = []
    for c in conds:
        m = c["mean_final_success"]
        lines.append(f"pair t_learn {label(c['t_learn_s'])}: mean final success "
                     + ("n/a" if m is None else f"{m:.2f} (sd {c['std_final_success']:.2f})"))
        lines += [f"  warning: {w}" for w in c.get("warnings", [])]
    return "\n".join(lines)
