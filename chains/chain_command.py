"""`python -m chains run chain`: transmission chains, summary, agents.csv, neural states, figures."""
from __future__ import annotations

import dataclasses
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from controller import state_io  # noqa: E402
from controller.network import dancer_network  # noqa: E402
from controller.state import NeuralState, StateError  # noqa: E402

from . import metrics, results  # noqa: E402
from .chain import advance_chains, chains_from_records, new_chains  # noqa: E402
from .durations import label  # noqa: E402
from .bus_pairs import bus_stack  # noqa: E402
from .executors import executor  # noqa: E402
from .pair import PAIR_BRAIN, PAIR_TASK, PairConfig  # noqa: E402
from .progress import progress_bar  # noqa: E402

BASE_BRAIN = PAIR_BRAIN
RESUMABLE = True      # checkpoints after every generation; `python -m chains resume DIR` continues


def initials_for(args, n: int) -> list:
    return [None] * n if args.no_expert else results.directions(args.initial, n)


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
        raise SystemExit(f"error: {out / CHECKPOINT}: unreadable checkpoint ({exc}); delete it to restart "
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


def run(args, params) -> dict:
    out = Path(args.out)
    seeds = [args.seed + i for i in range(args.runs)]
    initials = initials_for(args, args.runs)
    config = PairConfig(t_learn_s=args.t_learn, t_reset_s=args.t_reset,
                        task=dataclasses.replace(PAIR_TASK, da_reward=args.da_reward, da_punish=args.da_punish))
    chains, teachers = new_chains(seeds, initials)
    done = 0
    resumed = load_checkpoint(out)
    if resumed is not None:
        done, chains = resumed
        teachers = [c.agents[-1].state for c in chains]
    elif getattr(args, "resuming", False):                # `resume` of a run that had finished no generation
        print(f"{out}: no checkpoint (no generation had finished): starting at generation 1", flush=True)
    per_generation = round(args.t_learn / 0.1)
    with executor(args.workers, getattr(args, "dask", None)) as (pool, chunks), \
            bus_stack(getattr(args, "bus", False), args.runs, config, getattr(args, "lab", None),
                      getattr(args, "clock_scale", None) or 1.0, getattr(args, "zenoh_clients", None)) as stack, \
            progress_bar(per_generation * (args.generations - 1), f"{args.experiment} x{args.runs}",
                         enabled=not args.no_progress) as update:
        update(per_generation * done)
        for g in range(done + 1, args.generations):      # thesis §5.1: N generations = A0 + N - 1 learners
            advance_chains(chains, teachers, g, config, params, pool, chunks, stack=stack)
            if stack is not None:
                archive_outgoing(out, stack)
            save_checkpoint(out, g, chains, params)
            update(per_generation)
    few = results.few_responses([a.n_responses for c in chains for a in c.agents if a.n_responses is not None],
                                config.success_window, "the rates of R, L and N")
    summary = {
        "experiment": getattr(args, "experiment", "chain"), "command": getattr(args, "command_line", None) or results.command_line(), "seed": args.seed, "versions": results.versions(),
        "config": {"pair": {k: v for k, v in dataclasses.asdict(config).items() if k not in ("task", "action")},
                   "task": dataclasses.asdict(config.task), "action": dataclasses.asdict(config.action),
                   "brain": params.to_dict(), "runs": args.runs, "generations": args.generations,
                   "no_expert": args.no_expert, "initial": args.initial},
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
    }
    results.write_csv(out / "agents.csv", ["chain_seed", "initial", "generation", "R", "L", "N", "success",
                                           "weight_ratio"],
                      ([c.seed, c.initial or "", a.generation, a.rates["R"], a.rates["L"], a.rates["N"],
                        a.success, a.weight_ratio] for c in chains for a in c.agents))
    network = dancer_network()
    for c in chains:
        state_io.save(out / "states" / f"chain{c.seed}.npz", NeuralState.stack([a.state for a in c.agents]),
                      network, params, meta={"chain_seed": c.seed, "initial": c.initial,
                                             "generations": [a.generation for a in c.agents]})
    chain_figure(chains, out / "chains.png", args.t_learn)
    inheritance_figure(chains, out / "inheritance.png", args.t_learn)
    summary["files"] = ["agents.csv", "chains.png", "inheritance.png", "states/chain<seed>.npz (one row per generation)"]
    results.write_json(out / "summary.json", summary)
    return summary


def chain_figure(chains, path: Path, t_learn: float) -> None:
    """Per generation: each chain's rate of its initial direction (or of R without an expert), and w_L/w_R."""
    fig, (ax_s, ax_w) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for c in chains:
        g = [a.generation for a in c.agents]
        direction = c.initial or "R"
        ax_s.plot(g, [a.rates[direction] for a in c.agents], marker=".", alpha=0.7,
                  color={"R": "tab:red", "L": "tab:green"}.get(c.initial, "0.4"))
        ax_w.semilogy(g, [a.weight_ratio for a in c.agents], marker=".", alpha=0.7,
                      color={"R": "tab:red", "L": "tab:green"}.get(c.initial, "0.4"))
    ax_s.axhline(metrics.FAILED_BELOW, color="k", ls=":", lw=0.8)
    ax_s.set_ylabel("rate of the initial direction")
    ax_s.set_ylim(-0.02, 1.02)
    ax_s.set_title(f"{len(chains)} chain(s), t_learn {label(t_learn)}\n(red: R expert, green: L expert; "
                   "grey: no expert, the rate of R)", fontsize=10)
    ax_w.set_ylabel("w_L / w_R")
    ax_w.set_xlabel("generation")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def inheritance_figure(chains, path: Path, t_learn: float) -> None:
    """Figs. 5.8/5.9 (and 6.5): teacher's value against its learner's, with the identity line."""
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.3))
    panels = [("success rate", lambda a: a.success, False), ("rate of L", lambda a: a.rates["L"], False),
              ("w_L / w_R", lambda a: a.weight_ratio, True)]
    for ax, (name, measure, log) in zip(axes, panels):
        pts = metrics.inheritance_points(chains, measure)
        if pts:
            x, y = zip(*pts)
            ax.scatter(x, y, s=14, alpha=0.6)
        r2 = metrics.r2_identity(pts, log=log)
        if log:
            ax.set_xscale("log")
            ax.set_yscale("log")
            lo, hi = (min(min(p) for p in pts), max(max(p) for p in pts)) if pts else (0.5, 2)
            ax.plot([lo, hi], [lo, hi], "k--", lw=0.8)
        else:
            ax.plot([0, 1], [0, 1], "k--", lw=0.8)
            ax.set_xlim(-0.03, 1.03)
            ax.set_ylim(-0.03, 1.03)
        ax.set_xlabel(f"teacher (generation N): {name}")
        ax.set_ylabel("learner (generation N+1)")
        ax.set_title(f"{name}, R2 of y = x: " + ("n/a" if r2 is None else f"{r2:.2f}"), fontsize=9)
    fig.suptitle(f"Inheritance dynamics, t_learn {label(t_learn)}, {len(chains)} chain(s)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def report(summary: dict) -> str:
    lines = [f"warning: {w}" for w in summary.get("warnings", [])]
    fr = summary["fail_rate_by_generation"]
    if fr:
        lines.append("chain fail rate by generation: " + " ".join(f"{x:.2f}" for x in fr))
    for c in summary["chains"]:
        lines.append(f"  chain {c['seed']} (initial {c['initial'] or 'none'}): emerged at generation "
                     f"{c['emerged_generation']}, {c['breakdowns']} breakdown(s); rates of R by generation "
                     + " ".join(f"{a['rates']['R']:.2f}" if a['rates']['R'] is not None else "-" for a in c["agents"]))
    return "\n".join(lines)
