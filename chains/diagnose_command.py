"""`python -m chains diagnose emergence`: the mechanism of emergence (thesis §6.1.2, Fig. 6.1) on naive pairs.

Runs naive pairs as `run emergence` does and measures, before each pair's discovery, what the weights do per
dance and per crash episode, how often an episode has no meeting, how long the robots take to meet, where the
weight ratio stays, and the 80 % -> 90 % lag; writes summary.json, report.md, pairs.csv and fig6_1.png
(docs/metrics.md, "Emergence diagnostics").
"""
from __future__ import annotations

import argparse
import dataclasses
import types
import typing
from pathlib import Path

from controller.behaviours import ActionParams
from controller.params import BrainParams

from . import flag_types as ft
from . import results
from .durations import seconds
from .pair import PAIR_BRAIN, PAIR_TASK, PairConfig

GROUPS = {"pair": PairConfig, "task": type(PAIR_TASK), "action": ActionParams}    # --set: the brain, as `run` takes it


def parse_field(cls, flag: str, assignment: str) -> tuple[str, object]:
    """"NAME=VALUE" for a field of dataclass ``cls`` -> (name, typed value); a clear one-line error otherwise."""
    if "=" not in assignment:
        raise SystemExit(f"error: --{flag} expects NAME=VALUE, got {assignment!r}")
    name, raw = (part.strip() for part in assignment.split("=", 1))
    fields = {f.name: f for f in dataclasses.fields(cls) if f.name not in ("task", "action")}
    if name not in fields:
        raise SystemExit(f"error: --{flag} {name}: unknown field; known: {', '.join(fields)}")
    hint = typing.get_type_hints(cls)[name]
    kinds = typing.get_args(hint) if isinstance(hint, types.UnionType) else (hint,)
    text = raw.lower()
    try:
        if type(None) in kinds and text in ("none", "null", "off"):
            return name, None
        if bool in kinds:
            if text not in ("1", "0", "true", "false", "yes", "no"):
                raise ValueError
            return name, text in ("1", "true", "yes")
        if tuple in kinds:
            return name, tuple(float(x) for x in text.split("x"))
        for kind in (int, float, str):
            if kind in kinds:
                return name, kind(raw)
    except ValueError:
        pass
    raise SystemExit(f"error: --{flag} {name}={raw!r}: expected {getattr(hint, '__name__', hint)}")


def configs(args) -> tuple[PairConfig, BrainParams]:
    """The pair configuration and brain of the run: the experiments' constants with --pair/--task/--action/--set."""
    changes = {group: dict(parse_field(cls, group, a) for a in getattr(args, group)) for group, cls in GROUPS.items()}
    try:
        task = dataclasses.replace(PAIR_TASK, da_reward=args.da_reward, da_punish=args.da_punish, **changes["task"])
        action = dataclasses.replace(ActionParams(), **changes["action"])
        config = PairConfig(t_learn_s=args.t_learn, t_reset_s=args.t_reset, task=task, action=action, **changes["pair"])
        brain = ft.parse_assignments(args.set, PAIR_BRAIN)
    except (ValueError, TypeError) as exc:
        raise SystemExit(f"error: {exc}") from None
    return config, brain


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m chains diagnose", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="what", required=True)
    from .cli import common_flags, episode_flags, execution_flags
    from .experiments import EmergenceOptions

    em = sub.add_parser("emergence", help="the mechanism of emergence before discovery (thesis §6.1.2, Fig. 6.1)",
                        parents=[common_flags(EmergenceOptions.runs, "pairs"), episode_flags(EmergenceOptions),
                                 execution_flags(bus=False)])
    em.add_argument("--t-learn", type=seconds, default=EmergenceOptions.t_learn_s, help="interaction time (default 60m)")
    em.add_argument("--threshold", type=ft.open_fraction, default=EmergenceOptions.threshold,
                    help="discovery threshold (default 0.9, Fig. 6.2)")
    from .emergence_command import rates_flag
    rates_flag(em, EmergenceOptions.rates)
    for group, what in (("pair", "PairConfig"), ("task", "TaskParams"), ("action", "ActionParams")):
        em.add_argument(f"--{group}", action="append", default=[], metavar="NAME=VALUE",
                        help=f"change a field of {what} from the experiments' constants (repeatable)")
    return parser


def run(args) -> dict:
    from .diagnose import example_pairs, pair_mechanism, summarise_mechanism
    from .emergence import run_emergence
    from .executors import executor
    from .progress import progress_bar

    config, brain = configs(args)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    seeds = [args.seed + i for i in range(args.runs)]
    runs = []
    with executor(args.workers, args.dask) as (pool, chunks), \
            progress_bar(round(args.t_learn / 0.1), f"diagnose x{args.runs}", enabled=not args.no_progress) as update:
        run_emergence(seeds, config, brain, args.threshold, progress=update, pool=pool, chunks=chunks, keep_runs=runs,
                      rates=args.rates)
    ends = [t for t, _ in runs[0].episode_success]
    pairs = [pair_mechanism(r, ends, config.t_reset_s, args.threshold, rates=args.rates) for r in runs]
    config_record = {"pair": {k: v for k, v in dataclasses.asdict(config).items() if k not in ("task", "action")},
                     "task": dataclasses.asdict(config.task), "action": dataclasses.asdict(config.action),
                     "brain": brain.to_dict(), "runs": args.runs, "threshold": args.threshold, "rates": args.rates}
    summary = {
        **results.header("diagnose emergence", results.command_line(), config_record), "seed": args.seed,
        **summarise_mechanism(pairs),
        "examples": [runs[k].seed for k in example_pairs(pairs)],
        "per_pair": [{"seed": p.seed, "discovered_s": p.discovered_s, "discovered_80_s": p.discovered_80_s,
                      "lag_80_90_s": p.lag_80_90_s, "episodes_before": p.episodes, **p.kinds,
                      "band_share": p.band_share} for p in pairs],
        "files": ["report.md", "pairs.csv", "fig6_1.png"],
    }
    results.write_csv(out / "pairs.csv", ["seed", "discovered_s", "discovered_80_s", "lag_80_90_s", "episodes_before",
                                          *summary["episode_kinds"], "band_share"],
                      ([row[k] for k in ("seed", "discovered_s", "discovered_80_s", "lag_80_90_s", "episodes_before",
                                         *summary["episode_kinds"], "band_share")] for row in summary["per_pair"]))
    from .emergence_figures import draw_fig6_1

    draw_fig6_1(out / "fig6_1.png", [runs[k] for k in example_pairs(pairs)], [pairs[k] for k in example_pairs(pairs)],
                ends)
    (out / "report.md").write_text(report_markdown(summary))
    results.write_json(out / "summary.json", summary)
    return summary


def _fmt(value, digits: int = 3) -> str:
    return "-" if value is None else f"{value:.{digits}f}" if isinstance(value, float) else str(value)


def report_markdown(s: dict) -> str:
    c = s["connection_delta_per_episode"]
    names = [k for k in c["dance"] if k != "episodes"]
    lines = [f"# Emergence diagnostics ({s['pairs']} naive pairs, seeds {s['seed']}..{s['seed'] + s['pairs'] - 1})", "",
             f"Command: `{s['command']}`", "",
             "Before each pair's discovery (episodes ending at or before it; all episodes if never):", "",
             "| measure | value |", "|---|---|",
             f"| pre-discovery episodes | {s['pre_discovery_episodes']} |",
             "| episodes: dance / crash / meeting, no outcome / no meeting | "
             + " / ".join(_fmt(s["episode_shares"][k], 3) for k in ("dance", "crash", "meeting", "none")) + " |",
             f"| mean Δ(w_R + w_L) per dance episode | {_fmt(s['pathway_total_delta_per_episode']['dance'], 4)} |",
             f"| mean Δ(w_R + w_L) per crash episode | {_fmt(s['pathway_total_delta_per_episode']['crash'], 4)} |",
             f"| crash decrease / dance increase | {_fmt(s['crash_to_dance_ratio'], 4)} |",
             *(f"| mean Δ per {kind} episode of the pathway the agent chose first / of the other | "
               f"{_fmt(s['chosen_pathway_delta_per_episode'][kind]['chosen'], 4)} / "
               f"{_fmt(s['chosen_pathway_delta_per_episode'][kind]['other'], 4)} |" for kind in ("dance", "crash")),
             f"| reset to first meeting: mean / median (s) | {_fmt(s['first_meeting_s']['mean'], 2)} / "
             f"{_fmt(s['first_meeting_s']['median'], 2)} |",
             f"| share of time with w_L / w_R in [0.8, 1.25] | {_fmt(s['ratio_band']['share_of_time'], 3)} "
             f"({s['ratio_band']['pairs_mostly_in_band']} of {s['ratio_band']['pairs']} pairs mostly in it) |",
             f"| 80 % -> 90 % lag: mean / median / max (s) | {_fmt(s['lag_80_90_s']['mean'], 1)} / "
             f"{_fmt(s['lag_80_90_s']['median'], 1)} / {_fmt(s['lag_80_90_s']['max'], 1)} ({s['lag_80_90_s']['pairs']} pairs) |",
             "", "Mean change of each connection per episode, both agents pooled:", "",
             "| episode | episodes | " + " | ".join(names) + " |", "|---" * (len(names) + 2) + "|"]
    for kind in ("dance", "crash"):
        lines.append(f"| {kind} | {c[kind]['episodes']} | " + " | ".join(_fmt(c[kind][n], 4) for n in names) + " |")
    lines += ["", "Mechanism (issue 13): " + ("**holds**" if s["mechanism"]["holds"] else "**does not hold**"), ""]
    lines += [f"- {name}: {'yes' if ok else 'no'}" for name, ok in s["mechanism"]["checks"].items()]
    lines += ["", f"Fig. 6.1: `fig6_1.png` (pairs {', '.join(map(str, s['examples']))})", ""]
    return "\n".join(lines)


def main(argv) -> int:
    args = build_parser().parse_args(argv)
    summary = run(args)
    holds = "holds" if summary["mechanism"]["holds"] else "does not hold"
    print(f"diagnose emergence: {summary['pairs']} pairs, {summary['pre_discovery_episodes']} pre-discovery episodes; "
          f"Δ(w_R + w_L) dance {_fmt(summary['pathway_total_delta_per_episode']['dance'], 4)}, crash "
          f"{_fmt(summary['pathway_total_delta_per_episode']['crash'], 4)}; mechanism {holds}")
    print(f"wrote {Path(args.out) / 'summary.json'} and the files it lists")
    return 0
