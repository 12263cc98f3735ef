"""`python -m chains run pair`: isolated learner-expert pairs, summaries, figures, renderings."""
from __future__ import annotations

import dataclasses
import statistics
from pathlib import Path

import numpy as np

from controller.params import BrainParams

from . import pair_figures, results
from .durations import label
from .executors import executor
from .pair import PAIR_BRAIN, PAIR_TASK, PairConfig, episode_responses, run_pairs

BASE_BRAIN = PAIR_BRAIN      # --set changes these
from .progress import progress_bar


def _chunk_job(seeds, experts, config, params, record):
    runs, finals = run_pairs(seeds, experts, config, params, record=record)
    return runs, finals.state, finals.recordings


def run_condition(seeds, experts, config, params, pool, chunks: int, progress, record,
                  bus: bool = False, lab: str | None = None, clock_scale: float = 1.0,
                  clients=None) -> tuple[list, object, list]:
    """All runs of one t_learn, in this process or split over an executor (same numbers either way).

    ``bus``: every component runs as a separate process over Zenoh (chains.bus_stack); no renderings.
    ``clients``: over a secured router, the folder of the users' client configs.
    """
    if bus or lab:
        from .bus_pairs import bus_stack
        with bus_stack(True, len(seeds), config, lab, clock_scale, clients) as stack:
            runs, finals = run_pairs(seeds, experts, config, params, progress=progress, rig=stack.rig())
        return runs, finals.state, []
    if pool is None or len(seeds) < 2:
        runs, finals = run_pairs(seeds, experts, config, params, progress=progress, record=record)
        return runs, finals.state, finals.recordings
    parts = np.array_split(np.arange(len(seeds)), min(chunks, len(seeds)))
    futures = [pool.submit(_chunk_job, [seeds[i] for i in c], [experts[i] for i in c], config, params,
                           [(r - c[0], e) for r, e in record if c[0] <= r <= c[-1]]) for c in parts]
    out_runs, states, recordings = [], [], []
    for c, fut in zip(parts, futures):
        runs, state, recs = fut.result()
        out_runs += runs
        states.append(state)
        for rec in recs:
            rec.run += int(c[0])
        recordings += recs
        progress(round(config.t_learn_s / 0.1) * len(c) / len(seeds))
    from controller.state import NeuralState
    return out_runs, NeuralState.stack(states), recordings


def summarise(runs, config: PairConfig) -> dict:
    finals = [r.final_success for r in runs if r.final_success is not None]
    n_episodes = round(config.t_learn_s / config.t_reset_s + 0.4999)
    few = results.few_responses([len(r.responses) for r in runs], config.success_window, "final success")
    return {
        "t_learn_s": config.t_learn_s,
        "mean_final_success": statistics.fmean(finals) if finals else None,
        "std_final_success": statistics.pstdev(finals) if len(finals) > 1 else 0.0,
        "runs_without_responses": len(runs) - len(finals),
        "warnings": [few] if few else [],
        "runs": [{
            "seed": r.seed,
            "expert": r.expert,
            "final_success": r.final_success,
            "responses": episode_responses(r, n_episodes),
            "n_dances": sum(k == "dance" for _, _, k, _ in r.outcomes),
            "n_crashes": sum(k == "crash" for _, _, k, _ in r.outcomes),
            "final_weights": [float(x) for x in r.final_weights.ravel()],
        } for r in runs],
    }


def write_condition(out: Path, runs, state, recordings, config, params, brain_network, header: dict) -> dict:
    from chains.render import render_gif, render_strip
    from controller import state_io

    summary = {**header, **summarise(runs, config)}
    results.write_json(out / "summary.json", summary)
    rows = []
    for r in runs:
        by_episode = {}
        for t, ep, x in r.responses:
            by_episode.setdefault(ep, []).append(x)
        verdicts = {}
        for t, ep, kind, da in r.outcomes:
            verdicts.setdefault(ep, []).append((kind, da))
        for ep, (t_end, success) in enumerate(r.episode_success):
            v = verdicts.get(ep, [])
            rows.append([r.seed, r.expert, ep, round(ep * config.t_reset_s, 3), "".join(by_episode.get(ep, [])) or "-",
                         ";".join(k for k, _ in v) or "-", round(sum(da for _, da in v), 6), success])
    results.write_csv(out / "episodes.csv", ["seed", "expert", "episode", "t_start_s", "learner_responses",
                                             "observer", "da_total", "success_after"], rows)
    da_by_episode = {(r.seed, ep): sum(da for _, e, _, da in r.outcomes if e == ep) for r in runs
                     for ep in range(len(r.episode_success))}
    results.write_csv(out / "responses.csv", ["seed", "expert", "t_s", "episode", "response", "matches_expert",
                                              "episode_da_total"],
                      ([r.seed, r.expert, t, ep, x, x == r.expert, round(da_by_episode.get((r.seed, ep), 0.0), 6)]
                       for r in runs for t, ep, x in r.responses))
    state_io.save(out / "final_states.npz", state, brain_network, params,
                  meta={"experiment": "pair", "seeds": [r.seed for r in runs]})
    pair_figures.run_figure(runs[0], brain_network, config, out / "run0.png")
    for rec in recordings:
        stem = f"run{rec.run}_episode{rec.episode}"
        render_strip(rec, out / f"{stem}.png")
        render_gif(rec, out / f"{stem}.gif", every=2)
    summary["files"] = sorted(p.name for p in out.iterdir() if p.is_file() and p.name != "summary.json")
    results.write_json(out / "summary.json", summary)
    return summary


def run(args, params: BrainParams) -> dict:
    out = Path(args.out)
    task = dataclasses.replace(PAIR_TASK, da_reward=args.da_reward, da_punish=args.da_punish,
                               repeat_dance_s=args.repeat_dance if args.repeat_dance is not None else PAIR_TASK.repeat_dance_s)
    seeds = [args.seed + i for i in range(args.runs)]
    experts = results.directions(args.expert, args.runs)
    conditions = []
    total_ticks = sum(round(t / 0.1) for t in args.t_learn)
    header_base = {"experiment": "pair", "command": results.command_line(), "seed": args.seed,
                   "versions": results.versions()}
    with executor(args.workers, getattr(args, "dask", None)) as (pool, chunks), \
            progress_bar(total_ticks, f"pair x{args.runs}", enabled=not args.no_progress) as update:
        for t_learn in args.t_learn:
            config = PairConfig(t_learn_s=t_learn, t_reset_s=args.t_reset, learning=not args.no_learning, task=task)
            n_episodes = round(t_learn / args.t_reset + 0.4999)
            record = [(0, 0), (0, n_episodes - 1)] if args.render else []
            runs, state, recordings = run_condition(seeds, experts, config, params, pool, chunks, update, record,
                                                    bus=args.bus, lab=args.lab, clock_scale=args.clock_scale or 1.0,
                                                    clients=args.zenoh_clients)
            sub = out if len(args.t_learn) == 1 else out / f"t_learn_{label(t_learn)}"
            header = {**header_base, "config": {
                "pair": {k: v for k, v in dataclasses.asdict(config).items() if k not in ("task", "action")},
                "task": dataclasses.asdict(config.task), "action": dataclasses.asdict(config.action),
                "brain": params.to_dict(), "runs": args.runs, "expert": args.expert, "workers": args.workers}}
            from controller.network import dancer_network
            conditions.append(write_condition(sub, runs, state, recordings, config, params, dancer_network(), header))
    if len(conditions) > 1:
        top = {**header_base, "conditions": [
            {k: c[k] for k in ("t_learn_s", "mean_final_success", "std_final_success", "warnings")}
            for c in conditions]}
        results.write_json(out / "summary.json", top)
        pair_figures.success_vs_time_figure(top["conditions"], out / "success_vs_t_learn.png")
        return top
    return conditions[0]


def report(summary: dict) -> str:
    conds = summary.get("conditions", [summary])
    lines = []
    for c in conds:
        m = c["mean_final_success"]
        lines.append(f"pair t_learn {label(c['t_learn_s'])}: mean final success "
                     + ("n/a" if m is None else f"{m:.2f} (sd {c['std_final_success']:.2f})"))
        lines += [f"  warning: {w}" for w in c.get("warnings", [])]
    return "\n".join(lines)
