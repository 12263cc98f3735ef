"""A second stage of the one-model search: a study's best trials measured again on fresh seeds, at the sizes of
the held-out table, before any of them is measured on a reported seed set.

    nice -n 10 python bench/confirm_one_model.py --study one-model-v5 --top 5 --out confirm.jsonl
    nice -n 10 python bench/confirm_one_model.py --study one-model-v5 --trials 56,35 --out confirm.jsonl  # a second worker
    python bench/confirm_one_model.py --study one-model-v5 --table --out confirm.jsonl

A search trial runs 10 vats, 20 isolated pairs, 40-60 naive pairs and 10 chains per learning time, so the best of
fifty trials is an optimistic draw (docs/reproduction.md, "Study v5"). Here each candidate runs 20 vats, 50
isolated pairs, 60 naive pairs, 20 pairs per Fig. 6.3 condition and 10 chains per learning time on the
confirmation seeds (70000-74009: neither search seeds nor any reported seed set; --seed-base 80000 a second set,
80000-84009, for the same trials again), and the rule is the search's:
the best objective with the chain terms among the candidates that meet the mechanism. Each measurement is one
JSON line of --out (trial, overrides, result), so two workers can share the work and a table can be printed
from what is there.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from search_one_model import (SPACES, constraints, evaluate, fmt, measure_chains, result_cells,  # noqa: E402
                              trial_overrides)

CONFIRM_BASE = 70_000


def confirm_seeds(base: int = CONFIRM_BASE) -> dict:
    """Each part's first seed: base, base + 1000, ... (70000-74009 by default; 80000 on is a second set)."""
    return {part: base + 1000 * k for k, part in enumerate(("vat", "pairs", "emergence", "conditions", "chains"))}


CONFIRM_SEEDS = confirm_seeds()
CONFIRM_SIZES = {"vat": 20, "pairs": 50, "emergence": 60, "conditions": 20}


def measure(overrides: dict, seeds: dict = CONFIRM_SEEDS) -> dict:
    """Every term of the search's objective, with the chain terms, on the confirmation seeds."""
    result = evaluate(overrides, seeds=seeds, sizes=CONFIRM_SIZES)
    result["chains"] = measure_chains(overrides, seed0=seeds["chains"])
    result["ll_total_with_chains"] = result["ll_total"] + sum(result["chains"]["ll"].values())
    result["meets_mechanism"] = all(v <= 0 for v in constraints(result["mechanism"]).values())
    return result


def best_trials(study, top: int) -> list[int]:
    """The study's best measured trials that meet the mechanism, by objective."""
    ok = [t for t in study.trials if t.user_attrs.get("result") and t.value is not None
          and all(v <= 0 for v in t.constraints.values())]
    return [t.number for t in sorted(ok, key=lambda t: -t.value)[:top]]


def table(lines: list[dict], search_values: dict) -> str:
    rows = ["| trial (seed set) | search objective | confirmation objective (vat / pairs / 6.2 / 6.3 / chains) | mechanism | vat 100 %, "
            "median t_wmax | pairs 5/7/10/12 | Fig. 6.2 found, first/median/last | Fig. 6.3 found of 20 | chains failed "
            "(1 min gen. 1; 12 / 15 / 20 min) |", "|---" * 9 + "|"]
    for line in sorted(lines, key=lambda x: -x["result"]["ll_total_with_chains"]):
        r = line["result"]
        ll, ch, m = r["ll"], r["chains"], r["mechanism"]
        rows.append(
            f"| {line['trial']} ({line.get('seed_base', CONFIRM_BASE)}) | {fmt(search_values.get(line['trial']))} | {fmt(r['ll_total_with_chains'])} "
            f"({fmt(ll['vat'])} / {fmt(ll['pairs'])} / {fmt(ll['fig62'])} / {fmt(ll['fig63'])} / "
            f"{fmt(sum(ch['ll'].values()))}) | {fmt(m['crash_to_dance'], 2)}, {fmt(m['band'], 2)}"
            f"{'' if r['meets_mechanism'] else ' (fails)'} | {result_cells(r)} "
            f"| {', '.join(str(c['found']) for c in r['fig63'])} "
            f"| {ch['failed_1m_gen1']}; {' / '.join(str(v) for v in ch['failed_by_9'].values())} |")
    by_trial: dict = {}
    for line in lines:
        by_trial.setdefault(line["trial"], {})[line.get("seed_base", CONFIRM_BASE)] = line["result"]
    if any(len(sets) > 1 for sets in by_trial.values()):
        # the rule over several sets: the mean objective of the sets every compared trial was measured on
        rows += ["", "| trial | confirmation objective, mean over the seed sets (each) | meets the mechanism on every set |",
                 "|---|---|---|"]
        for trial, sets in sorted(by_trial.items(), key=lambda kv: -mean_objective(kv[1])):
            each = ", ".join(f"{b}: {fmt(r['ll_total_with_chains'])}" for b, r in sorted(sets.items()))
            meets = "yes" if all(r["meets_mechanism"] for r in sets.values()) else "no"
            rows.append(f"| {trial} | {fmt(mean_objective(sets))} ({each}) | {meets} |")
    return "\n".join(rows)


def mean_objective(sets: dict) -> float:
    return sum(r["ll_total_with_chains"] for r in sets.values()) / len(sets)


def main() -> None:
    import optuna
    from optuna.storages.journal import JournalFileBackend, JournalStorage

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--study", default=SPACES["v5"][0])
    parser.add_argument("--journal", default=str(Path(__file__).with_name("one_model_study.jsonl")))
    parser.add_argument("--top", type=int, help="measure the study's best N trials that meet the mechanism")
    parser.add_argument("--trials", help="comma-separated trial numbers to measure (instead of --top)")
    parser.add_argument("--out", type=Path, required=True, help="JSON lines, one per measured trial (appended)")
    parser.add_argument("--table", action="store_true", help="print what --out holds as a markdown table")
    parser.add_argument("--seed-base", type=int, default=CONFIRM_BASE,
                        help=f"first seed of the confirmation set (default {CONFIRM_BASE}; each part 1000 further on; "
                             "a multiple of 10000; a second set, e.g. 80000, measures the same trials again on other seeds)")
    args = parser.parse_args()
    if args.seed_base % 10_000 or not 70_000 <= args.seed_base <= 1_000_000:
        parser.error(f"--seed-base {args.seed_base}: a multiple of 10000 from 70000 to 1000000 (below are the search and "
                     "the reported seed sets; between, two sets would share seeds)")
    if args.top is not None and args.top < 1:
        parser.error(f"--top {args.top}: must be at least 1")
    if args.out.is_dir() or not args.out.parent.is_dir():
        parser.error(f"--out {args.out}: not a file in an existing folder")
    lines = []
    if args.out.exists():
        try:
            lines = [json.loads(x) for x in args.out.read_text().splitlines() if x.strip()]
            assert all(isinstance(x, dict) and {"study", "trial", "result"} <= set(x) for x in lines)
        except (OSError, ValueError, AssertionError) as exc:
            parser.error(f"--out {args.out}: not JSON lines written by this script ({exc!r}); nothing was added")
    if not Path(args.journal).is_file():
        parser.error(f"--journal {args.journal}: no such file")
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    try:
        study = optuna.load_study(study_name=args.study, storage=JournalStorage(JournalFileBackend(args.journal)))
    except KeyError:
        parser.error(f"--study {args.study}: no such study in {args.journal}")
    if args.trials:
        try:
            numbers = [int(x) for x in args.trials.split(",")]
        except ValueError:
            parser.error(f"--trials {args.trials!r}: not comma-separated trial numbers")
        bad = [n for n in numbers if not 0 <= n < len(study.trials) or "overrides" not in study.trials[n].user_attrs]
        if bad:
            parser.error(f"--trials: {bad} are not measured trials of {args.study}")
    else:
        numbers = best_trials(study, args.top) if args.top else []
    for n in numbers:
        overrides = trial_overrides(study.trials[n])
        result = measure(overrides, confirm_seeds(args.seed_base))
        line = {"study": args.study, "trial": n, "seed_base": args.seed_base, "overrides": overrides, "result": result}
        with args.out.open("a") as f:
            f.write(json.dumps(line, default=float) + "\n")
        lines.append(json.loads(json.dumps(line, default=float)))
        print(f"trial {n}: {result['ll_total_with_chains']:.1f}", flush=True)
    if args.table:
        print(table([x for x in lines if x["study"] == args.study], {t.number: t.value for t in study.trials}))


if __name__ == "__main__":
    main()
