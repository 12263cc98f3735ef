"""A population beside the transmission chains of thesis Chapter 5 at the same learning time.

    python -m chains run chain --runs 10 --seed 0 --out results/chain12        # the thesis's chain: 12 min
    python bench/population_chains.py --chain results/chain12/summary.json \
        --populations grid24.jsonl [long120.jsonl ...] [--pairs 10]

Chains: the transmission fidelity of a generation, the share of learners whose preferred direction at the
end of their learning role (the largest of their R / L / N rates, §4.2.1) is their teacher's (the expert's
direction for generation 1, the previous learner's preferred direction after), by generation and overall.
Populations (bench/population_grid.py --jsonl): inheritance (the share of agents that died with their birth
majority's direction, docs/metrics.md), pooled over agents, by lifetime.
Interactions in a learner's t_learn: for a chain learner, ``--pairs`` expert-learner pairs (chains.pair, the
chain's generation 1: reset every 15 s, facing) counted as the population counts them (a dance once per
episode that has one, every crash punishment); for a population agent, its interactions in the first half
of its life, the agents that lived a whole life inside the run.
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from population_grid import read_jsonl  # noqa: E402
from population_report import inheritance_counts  # noqa: E402


def preferred(rates) -> str | None:
    known = {d: v for d, v in rates.items() if v is not None}
    if not known:
        return None
    best = max(known.values())
    top = [d for d, v in known.items() if v == best]
    return top[0] if len(top) == 1 else None


def chain_fidelity(summary) -> tuple[dict, int, int]:
    """{generation: (matches, transmissions)} and the totals."""
    by_gen = {}
    for c in summary["chains"]:
        teacher = c["initial"]
        for a in c["agents"]:
            mine = preferred(a["rates"])
            if teacher is not None:
                k, n = by_gen.get(a["generation"], (0, 0))
                by_gen[a["generation"]] = (k + (mine == teacher), n + 1)
            teacher = mine
    return by_gen, sum(k for k, _ in by_gen.values()), sum(n for _, n in by_gen.values())


def pair_interactions(runs: int, t_learn_s: float) -> list[tuple[int, int]]:
    """(dances, crashes) of each learner of ``runs`` expert-learner pairs (R and L alternating) in t_learn_s."""
    from chains.pair import PairConfig, run_pairs

    seeds = list(range(runs))
    done, _ = run_pairs(seeds, ["R" if s % 2 == 0 else "L" for s in seeds], PairConfig(t_learn_s=t_learn_s))
    return [(len({ep for _, ep, kind, _ in r.outcomes if kind == "dance"}),
             sum(kind == "crash" for _, _, kind, _ in r.outcomes)) for r in done]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--chain", required=True, help="summary.json of `python -m chains run chain`")
    ap.add_argument("--populations", nargs="*", default=[], help="JSON lines of bench/population_grid.py --jsonl")
    ap.add_argument("--pairs", type=int, default=10, help="expert-learner pairs whose interactions are counted")
    args = ap.parse_args()
    summary = json.loads(Path(args.chain).read_text())
    t_learn = summary["config"]["pair"]["t_learn_s"]
    by_gen, k, n = chain_fidelity(summary)
    print(f"chains ({len(summary['chains'])}, t_learn {t_learn}): fidelity {k}/{n} = {k / n:.2f}; by generation "
          + " ".join(f"{g}:{a}/{b}" for g, (a, b) in sorted(by_gen.items())))
    g1 = by_gen.get(1, (0, 0))
    later = [v for g, v in by_gen.items() if g > 1]
    lk, ln = sum(a for a, _ in later), sum(b for _, b in later)
    print(f"  from the expert (generation 1): {g1[0]}/{g1[1]}; from a learner (generations 2+): {lk}/{ln}"
          + (f" = {lk / ln:.2f}" if ln else ""))
    print("  fail rate by generation: " + " ".join(f"{x:.2f}" for x in summary["fail_rate_by_generation"]))
    if args.pairs:
        counts = pair_interactions(args.pairs, float(t_learn))
        print(f"chain learner ({args.pairs} expert-learner pairs, {t_learn / 60:g} min): dances "
              f"{statistics.fmean(d for d, _ in counts):.1f}, crash punishments {statistics.fmean(c for _, c in counts):.1f}"
              f" per t_learn")
    groups = {}
    for r in (r for p in args.populations for r in read_jsonl(p)):
        groups.setdefault((r["lifetime_min"], r["m2_per_agent"], r["n"]), []).append(r)
    for (life, m2, n_agents), rs in sorted(groups.items()):
        k, total = map(sum, zip(*(inheritance_counts(r) for r in rs)))
        li = [x for r in rs for x in r["learning_interactions"]]
        dances = statistics.fmean(d for d, _ in li) if li else float("nan")
        crashes = statistics.fmean(c for _, c in li) if li else float("nan")
        print(f"population, {n_agents} agents, {m2:g} m² each, lifetime {life:g} min ({len(rs)} runs): inheritance "
              f"{k}/{total} = {k / total:.2f}; per agent in its first {life / 2:g} min: {dances:.1f} dances, "
              f"{crashes:.1f} crashes ({len(li)} agents)")


if __name__ == "__main__":
    main()
