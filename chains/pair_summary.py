"""The summary and files of a pair experiment's learning time: summary.json, episodes.csv, responses.csv, final
states, figures and renderings (docs/files.md)."""
from __future__ import annotations

import statistics
from pathlib import Path

from . import pair_figures, results
from .pair import PairConfig, episode_responses

RUN_FOLDER_FILES = ("summary.json", "experiment.toml")     # every run folder's own files, not listed in "files"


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


def write_condition(out: Path, runs, state, recordings, config, params, brain_network, header: dict,
                    warnings=()) -> dict:
    """``warnings``: more lines for the summary's warnings (a run the rig could not finish)."""
    from chains.render import render_gif, render_strip
    from controller import state_io

    summary = {**header, **summarise(runs, config)}
    summary["warnings"] += list(warnings)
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
    summary["files"] = sorted(p.name for p in out.iterdir() if p.is_file() and p.name not in RUN_FOLDER_FILES)
    results.write_json(out / "summary.json", summary)
    return summary
