"""`python -m chains run vat`: its flags, the options they make (chains.experiments.VatOptions), its report."""
from __future__ import annotations

from . import flag_types as ft
from .experiments import VatOptions

HELP = "brain-in-a-vat learning test (thesis §4.1.3)"
OPTIONS = VatOptions


def add_flags(parser) -> None:
    parser.add_argument("--rewarded", choices=("R", "L", "both"), default=VatOptions.rewarded,
                        help="rewarded response (default R, as in the thesis; both = alternate)")
    parser.add_argument("--minutes", type=ft.finite_float, default=VatOptions.minutes,
                        help="simulated minutes (default %(default)g)")
    parser.add_argument("--no-learning", action="store_true", help="freeze the weights (baseline)")


def options(args, brain) -> VatOptions:
    return VatOptions(runs=args.runs, seed=args.seed, rewarded=args.rewarded, minutes=args.minutes,
                      learning=not args.no_learning, brain=brain)


def report(summary: dict) -> str:
    agg = summary["aggregate"]
    t = agg["median_t_wmax_s"]
    lines = [
        f"vat: {agg['runs']} run(s); {agg['runs_fully_learned']} reached 100% rewarded responses in the last minute; "
        f"{agg['runs_reaching_wmax']} reached w_max (median {t / 60:.1f} min)" if t else
        f"vat: {agg['runs']} run(s); {agg['runs_fully_learned']} fully learned; none reached w_max",
    ]
    for r in summary["runs"]:
        rates = r["rates_last_minute"]
        tw = f"{r['t_wmax_s'] / 60:.1f} min" if r["t_wmax_s"] is not None else "never"
        fmt = lambda v: "-" if v is None else f"{v:.2f}"  # noqa: E731
        lines.append(f"  seed {r['seed']:>4} rewarded {r['rewarded']}: last minute R {fmt(rates['R'])} "
                     f"L {fmt(rates['L'])} N {fmt(rates['N'])}; first weight at w_max: {tw}")
    return "\n".join(lines)
