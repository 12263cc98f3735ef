"""The run folder of a population (chains.population): summary.json, CSVs, final states, figures (docs/files.md)."""
from __future__ import annotations

import dataclasses
from pathlib import Path

from controller.params import BrainParams

from . import results
from .population_metrics import inheritance, population_consensus


def config_record(config, params: BrainParams, rig: str = "in-process") -> dict:
    """``rig``: where the robots were: "in-process", "--bus" or "--lab <lab.toml>"."""
    return {"experiment": {**dataclasses.asdict(config), "arena_size": list(config.arena)}, "brain": params.to_dict(),
            "rig": rig}


def summarise(pop, header: dict) -> dict:
    t_consensus, direction = population_consensus(pop)
    last = pop.samples[-1] if pop.samples else {}
    return {
        **header,
        "warnings": [f"incomplete: {pop.stopped}; what was recorded until then is here"] if pop.stopped else [],
        "aggregate": {
            "agents_lived": len(pop.agents),
            "agents_died": sum(a.died_s is not None for a in pop.agents),
            "dances": sum(1 for *_, kind in pop.interactions if kind == "dance"),
            "crashes": sum(1 for *_, kind in pop.interactions if kind == "crash"),
            "wall_ticks": sum(a.wall_ticks for a in pop.agents),
            "consensus_t_s": t_consensus,
            "consensus_direction": direction,
            "final_shares": {d: last.get(f"share_{d}") for d in "RLN"},
            "final_domains": {d: last.get(f"domains_{d}") for d in "RL"},
            "inheritance": inheritance(pop.agents, pop.config.rolling),
        },
        "files": {"agents": "agents.csv", "samples": "samples.csv", "snapshots": "snapshots.csv",
                  "interactions": "interactions.csv", "final_states": "final_states.npz",
                  "figures": ["shares.png", "map.png", "population.gif"]},
    }


def write(pop, out: Path, params: BrainParams, header: dict, render: bool = True) -> dict:
    """Every file of the run folder, summary.json last; the summary."""
    from controller import state_io
    from controller.network import dancer_network

    summary = summarise(pop, header)
    rolling = pop.config.rolling
    results.write_csv(out / "agents.csv", ["agent", "slot", "kind", "seed", "born_s", "died_s", "responses", "preference",
                                           "R", "L", "N", "dance_ticks", "crashes", "wall_ticks", "majority_at_birth"],
                      ([a.agent, a.slot, a.kind, a.seed, a.born_s, a.died_s, len(a.responses), a.preference(rolling),
                        *(sum(x == d for _, x in a.responses) for d in "RLN"), a.dance_ticks, a.crashes,
                        a.wall_ticks, a.majority_at_birth] for a in pop.agents))
    keys = list(pop.samples[0]) if pop.samples else ["t_s"]
    results.write_csv(out / "samples.csv", keys, ([s[k] for k in keys] for s in pop.samples))
    results.write_csv(out / "snapshots.csv", ["t_s", "slot", "agent", "x_m", "y_m", "heading_rad", "age_s", "preference",
                                               "adult"],
                      pop.snapshots)
    results.write_csv(out / "interactions.csv", ["t_s", "agent_i", "agent_j", "kind"], pop.interactions)
    if pop.final_state is not None:
        state_io.save(out / "final_states.npz", pop.final_state, dancer_network(), params,
                      meta={"experiment": "population", "seed": pop.seed})
    else:
        del summary["files"]["final_states"]
    if render:
        from .population_figures import animation, map_figure, shares_figure
        shares_figure(pop, out / "shares.png")
        map_figure(pop, out / "map.png")
        animation(pop, out / "population.gif")
    else:
        del summary["files"]["figures"]
    results.write_json(out / "summary.json", summary)
    return summary
