"""`python -m chains run vat`: run, summarise, write files and the figure."""
from __future__ import annotations

import dataclasses
import statistics
from pathlib import Path

from controller.params import BrainParams

from . import figures, results
from .progress import progress_bar
from .vat import VatConfig, response_rates, run_vat


def run(args, params: BrainParams) -> dict:
    out = Path(args.out)
    config = VatConfig(minutes=args.minutes, learning=not args.no_learning)
    seeds = [args.seed + i for i in range(args.runs)]
    rewarded = results.directions(args.rewarded, args.runs)
    n_ticks = round(config.minutes * 60 / params.tick_s)
    with progress_bar(n_ticks, f"vat x{args.runs}", enabled=not args.no_progress) as update:
        runs, brain = run_vat(seeds, rewarded, config, params, progress=update)

    t_end = config.minutes * 60.0
    run_rows = []
    for res in runs:
        run_rows.append({
            "seed": res.seed,
            "rewarded": res.rewarded,
            "rates_last_minute": response_rates(res.responses, t_end - 60.0, t_end),
            "rates_first_minute": response_rates(res.responses, 0.0, 60.0),
            "t_wmax_s": res.t_wmax_s,
            "first_wmax_weight": res.first_wmax_weight,
            "n_responses": len(res.responses),
            "final_weights": {
                brain.network.weight_name(i, j): float(res.final_weights[i, j])
                for i, j in zip(*brain.network.edges)
            },
        })
    learned = [r for r in run_rows if r["rates_last_minute"][r["rewarded"]] == 1.0]
    t_wmax = [r["t_wmax_s"] for r in run_rows if r["t_wmax_s"] is not None]
    summary = {
        "experiment": "vat",
        "command": results.command_line(),
        "seed": args.seed,
        "config": {"experiment": dataclasses.asdict(config), "brain": params.to_dict(),
                   "network": brain.network.to_dict(), "runs": args.runs, "rewarded": args.rewarded},
        "versions": results.versions(),
        "aggregate": {
            "runs": len(run_rows),
            "runs_fully_learned": len(learned),
            "runs_reaching_wmax": len(t_wmax),
            "median_t_wmax_s": statistics.median(t_wmax) if t_wmax else None,
            "mean_rewarded_rate_last_minute": statistics.fmean(
                r["rates_last_minute"][r["rewarded"]] or 0.0 for r in run_rows),
        },
        "runs": run_rows,
        "files": {"figure": "vat.png", "responses": "responses.csv", "runs": "runs.csv",
                  "final_states": "final_states.npz"},
    }
    results.write_json(out / "summary.json", summary)
    results.write_csv(out / "responses.csv", ["seed", "rewarded", "t_s", "response"],
                      ([r.seed, r.rewarded, t, x] for r in runs for t, x in r.responses))
    names = [brain.network.weight_name(i, j) for i, j in zip(*brain.network.edges)]
    results.write_csv(out / "runs.csv", ["seed", "rewarded", "R_last_min", "L_last_min", "N_last_min", "t_wmax_s", *names],
                      ([r["seed"], r["rewarded"], *(r["rates_last_minute"][x] for x in "RLN"), r["t_wmax_s"],
                        *r["final_weights"].values()] for r in run_rows))
    brain.save(out / "final_states.npz", meta={"experiment": "vat", "seeds": seeds, "rewarded": rewarded})
    figures.vat_figure(runs, brain.network, params.w_max, config.minutes, out / "vat.png")
    return summary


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
