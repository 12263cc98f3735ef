"""`python -m chains pool DIR [DIR ...]`: several `run thesis` programmes (other seeds) side by side, and pooled.

The thesis's samples are small (10 chains per learning time, 20 pairs per reward condition, 8 long
chains), so one programme's figure can sit far from the thesis's by chance alone, or close to it by
chance. Pooling K programmes run with different ``--seed`` values gives each statistic K times the
sample and, where the thesis gives a count, the probability that a sample of the thesis's size drawn
from our model would give a count as far from ours as the thesis's (an exact binomial test).

Reads only the programmes' summary.json files; writes markdown (``--out FILE``, with the pooled
programme figures beside it, chains.programme_figures; else the markdown to stdout).
"""
from __future__ import annotations

import math
import statistics
from pathlib import Path

from controller.state_io import atomic_write_bytes

from . import metrics
from .chain import chains_from_records
from .emergence import median_discovery_time
from .programme_figures import draw_programmes
from .run_folders import RunFolderError, check_writable
from .programmes import (ProgrammeError, chain_sets, discovery_times, load_programme, pooled_discovery_times,
                         pooling_problems)
from .stats import binomial_p, sign_test, wilson_interval
from .thesis_values import (CHAIN_TIMES, LONG_CHAIN_EARLY, PAIR_TIMES, REWARD_CONDITIONS, THESIS_CHAINS,
                            THESIS_EMERGENCE, THESIS_FAILED_BY_9, THESIS_PAIRS, THESIS_TABLE_51, condition_folder)

def _header(*columns: str) -> list[str]:
    """A markdown table's header row and separator."""
    return ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]


def _section(title: str, *columns: str) -> list[str]:
    """A section heading and the header of its table."""
    return [f"## {title}", "", *_header(*columns)]


def _seed(programme: dict) -> str:
    seeds = {s.get("seed") for s in programme.values() if "seed" in s}
    return str(seeds.pop()) if len(seeds) == 1 else "?"


def _fmt(v, digits: int = 2) -> str:
    return "–" if v is None else f"{v:.{digits}f}"


def _minutes(s) -> str:
    return "not reached" if s is None else f"{s / 60:.1f}"


def pair_rows(programmes) -> list[str]:
    rows = _section("Isolated pairs (Figs. 4.12, 4.13): mean final success",
                    "t_learn", "per seed set", "pooled mean (sd), runs", "thesis")
    for t in PAIR_TIMES:
        per_set = [[r["final_success"] for r in p[f"pairs/t_learn_{t}"]["runs"] if r["final_success"] is not None]
                   if f"pairs/t_learn_{t}" in p else [] for p in programmes]
        pooled = [x for s in per_set for x in s]
        if not pooled:
            continue
        sd = statistics.pstdev(pooled)
        rows.append(f"| {t} | {' / '.join(_fmt(statistics.mean(s)) if s else '–' for s in per_set)} | "
                    f"{statistics.mean(pooled):.2f} ({sd:.2f}), {len(pooled)} | {THESIS_PAIRS.get(t, '–')} |")
    return rows


def chain_rows(programmes) -> list[str]:
    rows = _section("Transmission chains (Fig. 5.4): share of chains failed by generation g",
                    "t_learn", "failed by generation 9, per seed set", "pooled by generation 1 / 3 / 9",
                    "pooled by 9, 95% interval", "thesis", "p: 10 chains of ours giving the thesis's count")
    for t in CHAIN_TIMES:
        per_set = chain_sets(programmes, f"chain_{t}")
        pooled = [c for s in per_set for c in s if c.initial]
        if not pooled:
            continue
        rates = metrics.fail_rate_by_generation(pooled)
        at = lambda g: rates[min(g, len(rates)) - 1]  # noqa: E731
        failed = round(at(9) * len(pooled))
        lo, hi = wilson_interval(failed, len(pooled))
        counts = " / ".join(f"{round(metrics.fail_rate_by_generation(s)[-1] * len(s))} of {len(s)}" if s else "–"
                            for s in per_set)
        thesis = THESIS_FAILED_BY_9.get(t)
        p = f"{binomial_p(thesis[0], thesis[1], failed / len(pooled)):.2g}" if thesis else "–"
        rows.append(f"| {t} | {counts} | {at(1):.2f} / {at(3):.2f} / {at(9):.2f} ({failed} of {len(pooled)}) | "
                    f"{lo:.2f}–{hi:.2f} | {THESIS_CHAINS.get(t, '–')} | {p} |")
    return rows


def inheritance_rows(programmes) -> list[str]:
    rows = _section("Inheritance (Table 5.1): R² of the identity line, footnote 4",
                    "t_learn", "success rate: per seed set", "pooled", "thesis",
                    "weight ratio (log10): per seed set", "pooled", "thesis", "weight ratio above success rate (sets)")

    def r2(chains, measure, log=False):
        return metrics.r2_identity(metrics.inheritance_points(chains, measure), log=log)

    success = lambda a: a.success  # noqa: E731
    ratio = lambda a: a.weight_ratio  # noqa: E731
    for i, t in enumerate(CHAIN_TIMES):
        per_set = [s for s in chain_sets(programmes, f"chain_{t}") if s]
        if not per_set:
            continue
        pooled = [c for s in per_set for c in s]
        sr = [r2(s, success) for s in per_set]
        wr = [r2(s, ratio, log=True) for s in per_set]
        above = sum(w is not None and s is not None and w > s for s, w in zip(sr, wr))
        rows.append(f"| {t} | {' / '.join(map(_fmt, sr))} | {_fmt(r2(pooled, success))} | "
                    f"{THESIS_TABLE_51['SR'][i]:.2f} | {' / '.join(map(_fmt, wr))} | {_fmt(r2(pooled, ratio, log=True))} | "
                    f"{THESIS_TABLE_51['WR'][i]:.2f} | {above} of {len(per_set)} |")
    return rows


def _discovery_stats(times) -> dict:
    """Over all pairs, a pair that never discovered counting as later than any (None: not reached)."""
    found = sorted(t for t in times if t is not None)
    everyone = found + [math.inf] * (len(times) - len(found))
    q1, _, q3 = statistics.quantiles(everyone, n=4, method="inclusive") if len(everyone) > 1 else everyone * 3
    finite = lambda v: None if math.isinf(v) else v  # noqa: E731
    return {"n": len(times), "found": len(found), "first": found[0] if found else None,
            "median": median_discovery_time(found, len(times)), "q1": finite(q1), "q3": finite(q3),
            "last": found[-1] if found else None}


def emergence_rows(programmes) -> list[str]:
    rows = ["## Emergence (Figs. 6.2, 6.3): minutes to discover dancing", ""]
    sets = [p["emergence"] for p in programmes if "emergence" in p]
    if sets:
        pooled = pooled_discovery_times(programmes, "emergence")
        st = _discovery_stats(pooled)
        r = sum(s["directions"]["R"] for s in sets)
        l = sum(s["directions"]["L"] for s in sets)
        share22 = sum(t is not None and t <= 22 * 60 for t in pooled) / len(pooled)
        th = THESIS_EMERGENCE
        rows += [*_header("naive pairs, 1 h, 90%", "per seed set: first / median / last", "pooled: discovered",
                          "first", "quartiles", "median", "last", "share by 22 min", "R / L (p of balance)",
                          "thesis"),
                 f"| Fig. 6.2 | {' ; '.join(' / '.join(_minutes(_discovery_stats(discovery_times(s))[k]) for k in ('first', 'median', 'last')) for s in sets)} | "
                 f"{st['found']}/{st['n']} | {_minutes(st['first'])} | {_minutes(st['q1'])} to {_minutes(st['q3'])} | "
                 f"{_minutes(st['median'])} | {_minutes(st['last'])} | {share22:.2f} | {r} / {l} ({binomial_p(r, r + l, 0.5):.2g}) | "
                 f"60/60; first {th['first_min']}, median {th['median_min']}, all by {th['last_min']}; "
                 f"just over half by 22; {th['R']} / {th['L']} |", ""]
    rows += [*_header("DA_r, DA_p (80%)", "median per seed set", "pooled: discovered in 1 h", "first", "quartiles",
                      "median", "last", "share by 20 min")]
    conditions = {}
    for reward, punish in REWARD_CONDITIONS:
        name = condition_folder(reward, punish)
        sets = [p[name] for p in programmes if name in p]
        if not sets:
            continue
        # pair k of every condition of one programme shares its seed: key by (programme, seed)
        conditions[(reward, punish)] = {(i, pair["seed"]): pair["discovered_s"]
                                        for i, prog in enumerate(programmes) if name in prog for pair in prog[name]["pairs"]}
        pooled = pooled_discovery_times(programmes, name)
        st = _discovery_stats(pooled)
        rows.append(f"| {reward:g}, {punish:g} | {' / '.join(_minutes(_discovery_stats(discovery_times(s))['median']) for s in sets)} | {st['found']}/{st['n']} | "
                    f"{_minutes(st['first'])} | {_minutes(st['q1'])} to {_minutes(st['q3'])} | {_minutes(st['median'])} | "
                    f"{_minutes(st['last'])} | {sum(t is not None and t <= 1200 for t in pooled) / len(pooled):.2f} |")
    rows += ["", "Paired over the same seeds (each condition runs the same pairs; a pair that never discovers counts "
             "as later than any that does; two-sided sign test):", "",
             *_header("from → to", "later", "earlier", "same episode", "p", "thesis")]
    steps = [((1.0, -0.5), (1.0, -1.0), "stronger punishment slows"), ((0.5, -0.5), (0.5, -1.0), "stronger punishment slows"),
             ((1.0, -0.5), (0.5, -0.5), "lower reward slows"), ((1.0, -1.0), (0.5, -1.0), "lower reward slows")]
    inf = float("inf")
    for a, b, thesis in steps:
        if a not in conditions or b not in conditions:
            continue
        joined = [(conditions[a][key], conditions[b][key]) for key in conditions[a] if key in conditions[b]]
        pairs = [(inf if x is None else x, inf if y is None else y) for x, y in joined]
        later = sum(y > x for x, y in pairs)
        earlier = sum(y < x for x, y in pairs)
        rows.append(f"| ({a[0]:g}, {a[1]:g}) → ({b[0]:g}, {b[1]:g}) | {later} | {earlier} | {len(pairs) - later - earlier} | "
                    f"{sign_test(later, earlier):.2g} | {thesis} |")
    return rows


def long_chain_rows(programmes) -> list[str]:
    rows = _section("Long chains without experts (§6.2)",
                    "t_learn", "chains", "dancing first emerged: generations", "at 2–5", "at 1", "never",
                    "breakdowns per chain", "chains with a behaviour swap", "inheritance categories (Fig. 6.6)",
                    "thesis")
    for t in ("12m", "15m"):
        name = f"long_chain_{t}"
        records = [c for p in programmes if name in p for c in p[name]["chains"]]
        if not records:
            continue
        gens = [c["emerged_generation"] for c in records]
        chains = chains_from_records(records)
        cats = metrics.categories(metrics.inheritance_points(chains, lambda a: a.rates["L"]))
        lo, hi = LONG_CHAIN_EARLY
        early = sum(g is not None and lo <= g <= hi for g in gens)
        rows.append(f"| {t} | {len(records)} | {', '.join('–' if g is None else str(g) for g in sorted(gens, key=lambda g: (g is None, g)))} | "
                    f"{early} | {gens.count(1)} | {gens.count(None)} | "
                    f"{statistics.mean(c.breakdowns for c in chains):.2f} | {sum(c.swaps > 0 for c in chains)} | "
                    + ", ".join(f"{k} {v}" for k, v in cats.items())
                    + " | all 8 emerge at 2–5; 15m more stable than 12m; swaps at 12m |")
    return rows


def pool_markdown(programmes, figures=(), mixed=()) -> str:
    """The pooled report of ``programmes`` (chains.programmes.load_programme), linking ``figures``;
    ``mixed`` lists the configuration differences pooled anyway (--allow-mixed)."""
    seeds = [_seed(p) for p in programmes]
    lines = [f"# Thesis programme pooled over {len(programmes)} seed sets", "",
             "Seed sets (`run thesis --seed`): " + ", ".join(seeds) + ". Per-seed-set values are listed in that order.", ""]
    if mixed:
        lines += ["## Warning: mixed configurations", "",
                  "These programmes were not run with one configuration; the pooled values below mix them "
                  "(pooled with --allow-mixed):", "", *[f"- {m}" for m in mixed], ""]
    for block in (pair_rows, chain_rows, inheritance_rows, emergence_rows, long_chain_rows):
        lines += block(programmes) + [""]
    if figures:
        lines += ["## Figures (pooled)", ""] + [f"![]({f})" for f in figures] + [""]
    return "\n".join(lines)


def main(args) -> int:
    try:
        programmes = [load_programme(Path(p)) for p in args.dirs]
    except ProgrammeError as e:
        raise SystemExit(f"error: {e}") from None
    twice, mixed = pooling_problems(programmes, args.dirs)
    if twice:
        raise SystemExit(f"error: {twice[0]}: pooling would count those runs twice (n doubled, intervals too "
                         "narrow); pool programmes run with --seed values further apart than their run counts")
    if mixed and not args.allow_mixed:
        raise SystemExit(f"error: {mixed[0]}; pooling would mix two models: pool programmes of one configuration, "
                         "or pass --allow-mixed to pool them with every difference listed in the report")
    if not args.out:
        print(pool_markdown(programmes, mixed=mixed))
        return 0
    out = Path(args.out)
    try:
        if out.is_dir():
            raise RunFolderError(f"--out {out}: is a directory; give the markdown file to write")
        check_writable(out.parent, label=f"--out {out}")
    except RunFolderError as exc:
        raise SystemExit(f"error: {exc}") from None
    figures = draw_programmes(programmes, out.parent, prefix=f"{out.stem}_")
    atomic_write_bytes(out, pool_markdown(programmes, figures, mixed).encode())
    print(f"wrote {out} and {len(figures)} figures beside it")
    return 0
