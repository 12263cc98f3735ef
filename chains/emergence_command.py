"""`python -m chains run emergence`: two naive learners per pair, time to discover dancing (Figs. 6.2, 6.3)."""
from __future__ import annotations

import dataclasses
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from . import results  # noqa: E402
from .emergence import median_discovery_time, pair_rates, run_emergence  # noqa: E402
from .executors import executor  # noqa: E402
from .pair import PAIR_BRAIN, PAIR_TASK, PairConfig  # noqa: E402
from .progress import progress_bar  # noqa: E402

BASE_BRAIN = PAIR_BRAIN


def run(args, params) -> dict:
    out = Path(args.out)
    config = PairConfig(t_learn_s=args.t_learn, t_reset_s=args.t_reset,
                        task=dataclasses.replace(PAIR_TASK, da_reward=args.da_reward, da_punish=args.da_punish))
    seeds = [args.seed + i for i in range(args.runs)]
    with executor(args.workers, args.dask) as (pool, chunks), \
            progress_bar(round(args.t_learn / 0.1), f"emergence x{args.runs}", enabled=not args.no_progress) as update:
        runs = []
        found = run_emergence(seeds, config, params, args.threshold, progress=update, pool=pool, chunks=chunks,
                              bus=getattr(args, "bus", False), keep_runs=runs)
    times = sorted(d.discovered_s for d in found if d.discovered_s is not None)
    summary = {
        "experiment": "emergence", "command": results.command_line(), "seed": args.seed,
        "versions": results.versions(),
        "config": {"pair": {k: v for k, v in dataclasses.asdict(config).items() if k not in ("task", "action")},
                   "task": dataclasses.asdict(config.task), "brain": params.to_dict(), "runs": args.runs,
                   "threshold": args.threshold,
                   "discovery": "pair's mean R or L rate over the last 2 min > threshold (docs/metrics.md)"},
        "discovered": len(times),
        "first_s": times[0] if times else None,
        "median_s": median_discovery_time(times, len(found)),
        "last_s": times[-1] if len(times) == len(found) else None,
        "directions": {d: sum(x.direction == d for x in found) for d in ("R", "L")},
        "pairs": [dataclasses.asdict(d) for d in found],
        "files": ["emergence.png", "pairs.csv", "rates.csv"],
    }
    results.write_csv(out / "pairs.csv", ["seed", "discovered_s", "direction"],
                      ([d.seed, d.discovered_s, d.direction] for d in found))
    ends = [t for t, _ in runs[0].episode_success] if runs else []
    results.write_csv(out / "rates.csv", ["seed", "t_s", "pair_R", "pair_L", "pair_N"],
                      ([r.seed, t, round(x["R"], 4), round(x["L"], 4), round(x["N"], 4)]
                       for r in runs for t, x in pair_rates(r, ends)))
    fig, ax = plt.subplots(figsize=(6, 4))
    grid = np.linspace(0, args.t_learn, 200)
    ax.plot(grid / 60, [sum(t <= g for t in times) / len(found) for g in grid], lw=2)
    ax.set_xlabel("simulated time (min)")
    ax.set_ylabel("share of pairs that discovered dancing")
    ax.set_ylim(0, 1.02)
    ax.set_title(f"{len(found)} naive pairs; R {summary['directions']['R']}, L {summary['directions']['L']}")
    fig.tight_layout()
    fig.savefig(out / "emergence.png", dpi=110)
    plt.close(fig)
    results.write_json(out / "summary.json", summary)
    return summary


def report(summary: dict) -> str:
    fmt = lambda s: "-" if s is None else f"{s / 60:.1f} min"  # noqa: E731
    return (f"emergence: {summary['discovered']}/{len(summary['pairs'])} pairs discovered dancing; first "
            f"{fmt(summary['first_s'])}, median {fmt(summary['median_s'])}, last {fmt(summary['last_s'])}; "
            f"directions R {summary['directions']['R']} / L {summary['directions']['L']}")
