"""The summary, checkpoint and files of transmission chains (chain, long-chain): summary.json, agents.csv, every
agent's neural state, the figures (docs/files.md)."""
from __future__ import annotations

import dataclasses
from pathlib import Path

from controller import state_io
from controller.network import dancer_network
from controller.state import NeuralState, StateError

from . import metrics, results
from .chain import chains_from_records
from .chain_figures import chain_figure, inheritance_figure
from .run_folders import RunFolderError

CHECKPOINT = "checkpoint.npz"
LEGACY_CHECKPOINT = ("checkpoint.json", "checkpoint_states.npz")     # before one file held both


def chain_records(chains) -> list[dict]:
    return [{"seed": c.seed, "initial": c.initial,
             "agents": [{"generation": a.generation, "rates": a.rates, "success": a.success,
                         "weight_ratio": a.weight_ratio,
                         **({} if a.n_responses is None else {"n_responses": a.n_responses})}
                        for a in c.agents]} for c in chains]


def save_checkpoint(out: Path, generation: int, chains, params) -> None:
    """After a generation: every agent's state with the chain records in its manifest, one atomic file
    (one commit point: a crash leaves the previous checkpoint or this one, never a mix)."""
    states = NeuralState.stack([a.state for c in chains for a in c.agents])
    state_io.save(out / CHECKPOINT, states, dancer_network(), params,
                  meta={"generation": generation, "chains": chain_records(chains)})
    for name in LEGACY_CHECKPOINT:
        (out / name).unlink(missing_ok=True)


def _read_checkpoint(out: Path):
    """(generation, chain records, states) from the checkpoint file, or the two files of older runs."""
    if (out / CHECKPOINT).exists():
        states, _, _, meta = state_io.load(out / CHECKPOINT)
        return meta["generation"], meta["chains"], states
    import json
    record = json.loads((out / LEGACY_CHECKPOINT[0]).read_text())
    states, *_ = state_io.load(out / LEGACY_CHECKPOINT[1])
    return record["generation"], record["chains"], states


def load_checkpoint(out: Path):
    """(generation done, chains with their agents' states), or None when no generation has finished."""
    if not (out / CHECKPOINT).exists() and not (out / LEGACY_CHECKPOINT[0]).exists():
        return None
    try:
        generation, records, states = _read_checkpoint(out)
        chains = chains_from_records(records)
        rows = [a for c in chains for a in c.agents]
        if len(rows) != states.n_agents or not isinstance(generation, int):
            raise ValueError(f"{len(rows)} agent records for {states.n_agents} states")
    except (OSError, ValueError, KeyError, TypeError, StateError) as exc:
        raise RunFolderError(f"{out / CHECKPOINT}: unreadable checkpoint ({exc}); delete it to restart "
                             "the run from generation 1, or use another --out") from None
    for row, agent in enumerate(rows):
        agent.state = states.select(row)
    return generation, chains


def archive_outgoing(out: Path, stack) -> None:
    """The agents a bus run replaced on the robots, as read back from their controllers (--bus)."""
    for when, prefix, data in stack.outgoing:
        name = f"{when.replace(' ', '_')}_{prefix.removeprefix('epuck/').replace('/', '_')}.npz"
        state_io.atomic_write_bytes(out / "outgoing" / name, data)
    stack.outgoing.clear()


def summarise(chains, config, header: dict) -> dict:
    """The summary.json of finished chains (its files listed, written last by ``write_files``)."""
    few = results.few_responses([a.n_responses for c in chains for a in c.agents if a.n_responses is not None],
                                config.success_window, "the rates of R, L and N")
    return {
        **header,
        "rate_definition": "thesis §4.2.1: mean over the episodes ending in the last 2 min of the learning role "
                           "of the share of each response type among the agent's last 10 responses (docs/metrics.md)",
        "fail_rate_by_generation": metrics.fail_rate_by_generation(chains),
        "half_life": metrics.half_life(metrics.fail_rate_by_generation(chains)),
        "inheritance": {
            "success_r2": metrics.r2_identity(metrics.inheritance_points(chains, lambda a: a.success)),
            "weight_ratio_r2_log10": metrics.r2_identity(
                metrics.inheritance_points(chains, lambda a: a.weight_ratio), log=True),
            "l_rate_categories": metrics.categories(metrics.inheritance_points(chains, lambda a: a.rates["L"])),
        },
        "society_type": metrics.society_type(chains),
        "warnings": [few] if few else [],
        "chains": [{"seed": c.seed, "initial": c.initial, "emerged_generation": c.emerged_generation,
                    "breakdowns": c.breakdowns, "swaps": c.swaps, "agents": record["agents"]}
                   for c, record in zip(chains, chain_records(chains))],
        "files": ["agents.csv", "chains.png", "inheritance.png", "states/chain<seed>.npz (one row per generation)"],
    }


def config_of(options, config, params) -> dict:
    """The resolved configuration a chain summary records."""
    return {"pair": {k: v for k, v in dataclasses.asdict(config).items() if k not in ("task", "action")},
            "task": dataclasses.asdict(config.task), "action": dataclasses.asdict(config.action),
            "brain": params.to_dict(), "runs": options.runs, "generations": options.generations,
            "no_expert": options.no_expert, "initial": options.initial}


def write_files(out: Path, chains, summary: dict, params, t_learn_s: float) -> None:
    """agents.csv, every chain's agent states, the figures, and summary.json last."""
    results.write_csv(out / "agents.csv", ["chain_seed", "initial", "generation", "R", "L", "N", "success",
                                           "weight_ratio"],
                      ([c.seed, c.initial or "", a.generation, a.rates["R"], a.rates["L"], a.rates["N"],
                        a.success, a.weight_ratio] for c in chains for a in c.agents))
    network = dancer_network()
    for c in chains:
        state_io.save(out / "states" / f"chain{c.seed}.npz", NeuralState.stack([a.state for a in c.agents]),
                      network, params, meta={"chain_seed": c.seed, "initial": c.initial,
                                             "generations": [a.generation for a in c.agents]})
    chain_figure(chains, out / "chains.png", t_learn_s)
    inheritance_figure(chains, out / "inheritance.png", t_learn_s)
    results.write_json(out / "summary.json", summary)
