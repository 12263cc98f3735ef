"""`python -m chains run thesis`: its flags, the options they make (chains.experiments.ThesisOptions), its report."""
from __future__ import annotations

from . import flag_types as ft
from .experiments import ThesisOptions

HELP = "every experiment of Chapters 4-6 and report.md"
OPTIONS = ThesisOptions


def add_flags(parser) -> None:
    parser.add_argument("--scale", type=ft.thesis_scale, default=ThesisOptions.scale,
                        help="fraction of the thesis's run counts (default 1)")


def options(args, brain) -> ThesisOptions:
    return ThesisOptions(seed=args.seed, scale=args.scale, workers=args.workers, dask=args.dask, brain=brain)


def report(summary: dict) -> str:
    return f"thesis programme (scale {summary['scale']:g}) done in {summary['total_wall_s']:.0f} s; see report.md"
