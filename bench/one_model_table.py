"""The one-model table: every thesis figure beside ours on held-out seeds, with the log-likelihood of each.

    python bench/one_model_table.py --thesis RUN_THESIS_DIR                      # the experiments' defaults
    python bench/one_model_table.py --trial 16 --thesis DIR                      # a trial of study one-model-v2
    python bench/one_model_table.py --thesis DIR --json table.json               # also the numbers, as JSON
    python bench/one_model_table.py --result table.json --thesis DIR             # the table again, not re-measured
    python bench/one_model_table.py --result new.json --beside "earlier=old.json"  # with other tables' columns

The vat, isolated pairs, Fig. 6.2 and Fig. 6.3 terms are bench/search_one_model.py's objective (the same
functions), measured on the reported seed sets instead of the search seeds: vats 0-19, isolated pairs 0-49 (the
thesis's 50), the 60 naive pairs of Fig. 6.2 on seeds 0-59, 40 pairs per Fig. 6.3 condition on 2000-2039. The
chain terms come from a `python -m chains run thesis` folder run on the same model (seed 0: chains on seeds
0-9, long chains 0-3):

- Fig. 5.4: the binomial probability of the thesis's failed-chain counts by generation 9 (12 min: 4 of 10; 15
  and 20 min: none) under our fail share, and of "nearly all" (9 or 10 of 10) 1-minute chains failing at
  generation 1 (add-half smoothed; search_one_model.ll_chains, the terms the search scores candidates by);
- Table 5.1: at how many of 7, 10, 12, 15 min the weight-ratio R² is above the success-rate R² (no likelihood:
  the thesis gives one value per time);
- §6.2: the probability that all 8 long chains (4 at 12 min, 4 at 15 min here) first dance at generation 2-5,
  under our share.
The mechanism of §6.1.2 is measured on the Fig. 6.2 pairs (chains/diagnose.py).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np
from scipy import stats

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from search_one_model import CONDITIONS, THESIS_PAIRS, evaluate, ll_chains, trial_overrides  # noqa: E402
from chains.thesis_values import LONG_CHAIN_EARLY, THESIS_FAILED_BY_9  # noqa: E402

HELD_OUT = {"vat": 0, "pairs": 0, "emergence": 0, "conditions": 2000}
SIZES = {"vat": 20, "pairs": 50, "emergence": 60, "conditions": 40}


def smoothed(k: int, n: int) -> float:
    return (k + 0.5) / (n + 1)


def chain_terms(thesis: Path) -> list[tuple]:
    """(figure, thesis, ours, log-likelihood or None) rows from a `run thesis` folder."""
    load = lambda name: json.loads((thesis / name / "summary.json").read_text())  # noqa: E731
    one = load("chain_1m")
    n = len(one["chains"])
    failed_1 = round(one["fail_rate_by_generation"][0] * n)
    by_9 = {t: round(load(f"chain_{t}")["fail_rate_by_generation"][-1] * n) for t in THESIS_FAILED_BY_9}
    ll = iter(ll_chains(failed_1, by_9, n).values())
    rows = [("Fig. 5.4: 1-min chains failed at generation 1", "nearly all", f"{failed_1}/{n}", next(ll))]
    rows += [(f"Fig. 5.4: {t} chains failed by generation 9", f"{k}/{total}", f"{by_9[t]}/{n}", next(ll))
             for t, (k, total) in THESIS_FAILED_BY_9.items()]
    above = []
    for t in ("7m", "10m", "12m", "15m"):
        inh = load(f"chain_{t}")["inheritance"]
        wr, sr = inh["weight_ratio_r2_log10"], inh["success_r2"]
        above.append(f"{t} {'yes' if wr is not None and sr is not None and wr > sr else 'no'}")
    rows.append(("Table 5.1: weight-ratio R² above success-rate R²", "at 7, 10, 12, 15 min", ", ".join(above), None))
    firsts = [c["emerged_generation"] for t in ("12m", "15m") for c in load(f"long_chain_{t}")["chains"]]
    early = sum(g is not None and LONG_CHAIN_EARLY[0] <= g <= LONG_CHAIN_EARLY[1] for g in firsts)
    rows.append(("§6.2: long chains first dance at generation 2-5", "8 of 8",
                 f"{early} of {len(firsts)} (generations {', '.join(str(g) for g in firsts)})",
                 8 * math.log(smoothed(early, len(firsts)))))
    return rows


def fmt(x, d=1):
    return "–" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.{d}f}"


def rows_of(result: dict) -> list[tuple]:
    v, ll, e, m = result["vat"], result["ll"], result["fig62"], result["mechanism"]
    rows = [("Vat (§4.1.3): runs at 100 % rewarded; median time to w_max", "≥ 9 of 10; ≈ 8 min",
             f"{v['full']}/{v['n']}; {fmt(v['median_t_wmax_min'])} min", ll["vat"]),
            ("Isolated pairs (Fig. 4.13) at 5 / 7 / 10 / 12 min", " / ".join(f"{x:.2f}" for x in THESIS_PAIRS.values()),
             " / ".join(f"{result['pairs'][k]:.2f}" for k in sorted(result["pairs"], key=float)), ll["pairs"]),
            ("Fig. 6.2: found; first / median / last (min)", "60/60; 8 / 22 / 47",
             f"{e['found']}/{e['n']}; {fmt(e['first'])} / {fmt(e['median'])} / {fmt(e['last'])}", ll["fig62"])]
    parts = result["ll_fig63_parts"]
    for (r, p), c in zip(CONDITIONS, result["fig63"]):
        rows.append((f"Fig. 6.3 ({r:g}, {p:g}): found; median (min)", "all or almost all",
                     f"{c['found']}/{c['n']}; {fmt(c['median'])}", parts[f"all found ({r}, {p})"]))
    for label, value in parts.items():
        if not label.startswith("all found"):
            rows.append((f"Fig. 6.3: {label}", "yes", "(resampled 20-pair medians)", value))
    rows.append(("§6.1.2 mechanism: crash / dance of Δ(w_R + w_L); share of time in [0.8, 1.25]", "≥ 0.33; > 0.5",
                 f"{fmt(m['crash_to_dance'], 2)}; {fmt(m['band'], 2)} ({'holds' if m['holds'] else 'fails'})", None))
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--trial", type=int, help="a trial of --study (default: the experiments' constants)")
    parser.add_argument("--study", default="one-model-v2", help="the study of --trial (default one-model-v2)")
    parser.add_argument("--journal", default=str(Path(__file__).with_name("one_model_study.jsonl")))
    parser.add_argument("--thesis", type=Path, help="a `run thesis` folder on the same model, for the chain terms")
    parser.add_argument("--json", type=Path, help="write the measurements here too")
    parser.add_argument("--result", type=Path, help="the measurements of an earlier --json instead of measuring again")
    parser.add_argument("--beside", action="append", default=[], metavar="LABEL=JSON",
                        help="another table's --json, printed as two more columns (ours, log-likelihood); repeatable")
    args = parser.parse_args()
    beside = []
    for item in args.beside:
        label, sep, path = item.partition("=")
        try:
            if not sep:
                raise ValueError("not LABEL=JSON")
            earlier = json.loads(Path(path).read_text())
            beside.append((label, {r[0]: r for r in earlier["rows"]}, earlier["joint"]))
        except (OSError, ValueError, KeyError, TypeError, IndexError) as exc:
            parser.error(f"--beside {item!r}: not LABEL=a table JSON written by --json ({exc!r})")
    overrides = {}
    if args.trial is not None:
        import optuna
        from optuna.storages.journal import JournalFileBackend, JournalStorage
        try:
            study = optuna.load_study(study_name=args.study, storage=JournalStorage(JournalFileBackend(args.journal)))
        except KeyError:
            parser.error(f"--study {args.study}: no such study in {args.journal}")
        if not 0 <= args.trial < len(study.trials) or "overrides" not in study.trials[args.trial].user_attrs:
            parser.error(f"--trial {args.trial}: not a measured trial of {args.study} (it has {len(study.trials)})")
        overrides = trial_overrides(study.trials[args.trial])
    if args.thesis and not (args.thesis / "summary.json").is_file():
        parser.error(f"--thesis {args.thesis}: not a finished `run thesis` folder (no summary.json)")
    if args.result:
        try:
            earlier = json.loads(args.result.read_text())
            overrides, result = earlier["overrides"], earlier["result"]
        except (OSError, ValueError, KeyError, TypeError) as exc:
            parser.error(f"--result {args.result}: not a table JSON written by --json ({exc!r})")
    else:
        result = evaluate(overrides, seeds=HELD_OUT, sizes=SIZES)
    rows = rows_of(result) + (chain_terms(args.thesis) if args.thesis else [])
    total = sum(r[3] for r in rows if r[3] is not None)
    head = "".join(f" {label} | log-lik |" for label, _, _ in beside)
    print(f"| figure | thesis | ours (held-out seeds) | log-likelihood |{head}\n|---|---|---|---|" + "---|---|" * len(beside))
    for figure, thesis, ours, ll in rows:
        other = "".join(f" {b[figure][2]} | {fmt(b[figure][3])} |" if figure in b else " – | – |" for _, b, _ in beside)
        print(f"| {figure} | {thesis} | {ours} | {fmt(ll)} |{other}")
    print(f"| **joint** | | | **{total:.1f}** |" + "".join(f" | **{joint:.1f}** |" for _, _, joint in beside))
    if args.json:
        args.json.write_text(json.dumps({"overrides": overrides, "result": result, "rows": rows, "joint": total},
                                        indent=1, default=float))


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
