"""The analyses of docs/populations.md from the JSON lines of bench/population_grid.py --jsonl.

    python bench/population_report.py cells RUNS.jsonl [--table EARLIER.md] [--csv docs/population-runs.csv]
    python bench/population_report.py persistence RUNS.jsonl [--null-runs 1000]
    python bench/population_report.py compare RUNS.jsonl [--null-runs 1000]

`cells`: per cell (N, spawn, initial experts) over its seeds: the mean share of the last hour's more common
direction among the adults, how many runs reached consensus, inheritance (mean over runs, and pooled over
agents), domains and border share.

`persistence`, per group of runs: inheritance tested against 0.5 (scipy.stats.binomtest, over runs and, pooled,
over agents), and four measures against a null without transmission built from the runs themselves: every
agent's R and L swapped with probability 1/2, independently (each agent keeps its own history: when it
responds, how often it changes its mind, when it is an adult; what is lost is any agreement between agents).
Without transmission, and with R and L symmetric, the swapped runs are as likely as the real one. The
measures: inheritance from the samples (an agent's direction at its last sample against all agents' majority
at the sample before its birth), the adults' majority flips per lifetime, its longest spell, the run's lean
(the adults' mean vote for R against L after the first half lifetime: a majority that outlives its agents
makes it large), and the last hour's border share. p: the share of null draws at least as extreme as the observed mean over the runs.

`compare`: the spawn policies against each other, within each group of runs that differ only in the policy: each
run's majority flips and lean against its own swap null (flips over the null's mean, lean minus the null's mean),
and the difference of two policies' means over their runs tested by permuting the runs between them
(scipy.stats.permutation_test, two-sided).
"""
from __future__ import annotations

import argparse
import csv
import math
import statistics
import sys
from pathlib import Path

import numpy as np
from scipy import stats

sys.path.insert(0, str(Path(__file__).resolve().parent))

from population_grid import read_jsonl  # noqa: E402

T, ADULTS, SHARE_R, SHARE_L, SHARE_N, BORDER, DOM_R, DOM_L, LARGEST = range(9)   # columns of a run's "samples"


def experts_label(r) -> str:
    return ",".join(f"{d}:{k}" for d, k in r["experts"]) or "none"


def majority_share(r) -> float | None:
    """The last hour's more common direction's mean share of the adults."""
    return None if r["R"] is None else max(r["R"], r["L"])


def fmt(v, digits=2):
    return "–" if v is None else f"{v:.{digits}f}"


def mean_of(values):
    values = [v for v in values if v is not None]
    return statistics.fmean(values) if values else None


def inheritance_counts(r) -> tuple[int, int]:
    """(agents whose final direction is their birth majority, agents with both a direction and a birth majority)."""
    pairs = [(p, m) for p, m, *_ in r["inherit"] if p in ("R", "L") and m in ("R", "L")]
    return sum(p == m for p, m in pairs), len(pairs)


def rows_from_table(path, hours=2.0, m2_per_agent=1.0, lifetime_min=24.0) -> list[dict]:
    """Runs from a per-run markdown table of bench/population_grid.py (an earlier session's, in docs): the row
    fields the cells analysis reads, without the samples."""
    rows = []
    for line in Path(path).read_text().splitlines():
        cols = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cols) != 11 or not cols[0].isdigit():
            continue
        n, spawn, ex, seed, cons, shares, dom, border, inter, inh, speed = cols
        num = lambda v: None if v == "–" else float(v)  # noqa: E731
        r_, l_, n_ = (num(v) for v in shares.split(" / "))
        dances, crashes = (num(v) for v in inter.split(" / "))
        rows.append({"n": int(n), "spawn": spawn, "experts": [] if ex == "none" else
                     [[d, int(k)] for d, k in (e.split(":") for e in ex.split(","))], "seed": int(seed), "hours": hours,
                     "m2_per_agent": m2_per_agent, "lifetime_min": lifetime_min, "speed": float(speed),
                     "consensus_t_min": None if cons == "–" else float(cons.split()[0]),
                     "consensus": None if cons == "–" else cons.split()[1], "R": r_, "L": l_, "N": n_,
                     "domains": num(dom), "border": num(border), "dances_per_agent_hour": dances,
                     "crashes_per_agent_hour": crashes, "inheritance": num(inh), "inherit": None})
    return rows


# ---- cells -----------------------------------------------------------------------------------------------
def cells(rows, csv_path=None) -> str:
    groups = {}
    for r in rows:
        groups.setdefault((r["n"], r["spawn"], experts_label(r)), []).append(r)
    lines = ["| N | spawn | initial experts | runs (seeds) | majority share, mean (range) | consensus reached | "
             "inheritance, mean of runs (agents pooled) | domains | border |",
             "|---|---|---|---|---|---|---|---|---|"]
    for (n, spawn, ex), rs in groups.items():
        shares = [majority_share(r) for r in rs]
        reached = [r for r in rs if r["consensus"]]
        counted = [inheritance_counts(r) for r in rs if r.get("inherit") is not None]
        k, total = map(sum, zip(*counted)) if counted else (0, 0)
        pooled = "" if not total else f" ({k}/{total} = {k / total:.2f}" + (
            f", {len(counted)} runs" if len(counted) < len(rs) else "") + ")"
        seeds = ",".join(str(r["seed"]) for r in rs)
        lines.append(f"| {n} | {spawn} | {ex} | {len(rs)} ({seeds}) | {fmt(mean_of(shares))} ({fmt(min(shares))}–"
                     f"{fmt(max(shares))}) | {len(reached)} of {len(rs)} | {fmt(mean_of(r['inheritance'] for r in rs))}"
                     f"{pooled} | {fmt(mean_of(r['domains'] for r in rs), 1)} "
                     f"| {fmt(mean_of(r['border'] for r in rs))} |")
    inh = [r["inheritance"] for r in rows if r["inheritance"] is not None]
    above, below = sum(v > 0.5 for v in inh), sum(v < 0.5 for v in inh)
    test = stats.binomtest(above, above + below, 0.5, alternative="greater") if above + below else None
    lines.append("")
    lines.append(f"All {len(rows)} runs: majority share {fmt(mean_of(majority_share(r) for r in rows))}, consensus reached in "
                 f"{sum(bool(r['consensus']) for r in rows)}; inheritance mean {fmt(mean_of(inh))}, above 0.5 in {above} and "
                 f"below in {below} runs" + (f" (binomtest one-sided p = {test.pvalue:.2g})" if test else ""))
    if csv_path:
        keys = ["n", "m2_per_agent", "lifetime_min", "hours", "spawn", "experts", "seed", "consensus_t_min", "consensus",
                "R", "L", "N", "domains", "border", "dances_per_agent_hour", "crashes_per_agent_hour", "inheritance",
                "speed"]
        with open(csv_path, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(keys)
            for r in rows:
                w.writerow([experts_label(r) if k == "experts" else
                            (f"{r[k]:.4g}" if isinstance(r[k], float) else ("" if r[k] is None else r[k])) for k in keys])
    return "\n".join(lines)


# ---- persistence ---------------------------------------------------------------------------------------------
SIGN = {"R": 1, "L": -1}


class Snapshots:
    """A run's samples as arrays: sign[k, slot] (+1 R, -1 L, 0 N or none), agent[k, slot], adult[k, slot], xy."""

    def __init__(self, r):
        snaps = r["snapshots"]
        self.t = np.array([s[0] for s in snaps], dtype=float)
        self.agent = np.array([s[1] for s in snaps], dtype=np.int64)
        self.sign = np.array([[SIGN.get(c, 0) for c in s[2]] for s in snaps], dtype=np.int64)
        self.adult = np.array([[c == "1" for c in s[3]] for s in snaps], dtype=bool)
        self.xy = np.stack([np.array([s[4] for s in snaps]), np.array([s[5] for s in snaps])], axis=-1) / 1000.0
        self.n_agents = int(self.agent.max()) + 1
        self.min_adults = max(2, math.ceil(r["n"] / 4))
        # the dead agents born inside the run: their last sample, and the sample before their first
        last_k = {}
        first_k = {}
        for k in range(len(self.t)):
            for slot, a in enumerate(self.agent[k]):
                first_k.setdefault(int(a), (k, slot))
                last_k[int(a)] = (k, slot)
        end = len(self.t) - 1
        born = [(a, first_k[a][0] - 1, last_k[a]) for a in first_k if first_k[a][0] > 0 and last_k[a][0] < end]
        self.heir = np.array([a for a, _, _ in born], dtype=np.int64)
        self.heir_birth_k = np.array([b for _, b, _ in born], dtype=np.int64)
        self.heir_last = np.array([[k, slot] for _, _, (k, slot) in born], dtype=np.int64).reshape(-1, 2)
        # neighbouring adult pairs with a direction over the last hour: (sample, i, j)
        late = np.flatnonzero(self.t > self.t[-1] - 3600.0)
        pairs = []
        for k in late:
            idx = np.flatnonzero(self.adult[k] & (self.sign[k] != 0))
            for u, i in enumerate(idx):
                for j in idx[u + 1:]:
                    if math.dist(self.xy[k, i], self.xy[k, j]) < 0.5:
                        pairs.append((k, i, j))
        self.pairs = np.array(pairs, dtype=np.int64).reshape(-1, 3)

    def measures(self, swap, lifetime_s):
        """Inheritance (snapshot-based), majority flips per lifetime, longest spell in lifetimes, the run's lean, the
        last hour's border share, with every agent whose ``swap`` is -1 seeing R as L and L as R."""
        sign = self.sign * swap[self.agent]
        # inheritance: the direction at an agent's last sample against the majority of all agents just before its birth
        final = sign[self.heir_last[:, 0], self.heir_last[:, 1]]
        birth = np.sign(sign[self.heir_birth_k].sum(axis=1))
        ok = (final != 0) & (birth != 0)
        inherit = (int((final[ok] == birth[ok]).sum()), int(ok.sum()))
        # the adults' majority direction at each sample with enough adults, ties left out
        votes = (sign * self.adult).sum(axis=1)
        valid = (self.adult.sum(axis=1) >= self.min_adults) & (votes != 0)
        d, t = np.sign(votes[valid]), self.t[valid]
        if len(d):
            change = np.flatnonzero(d[1:] != d[:-1]) + 1
            starts = np.concatenate([[t[0]], t[change]])
            lengths = np.diff(np.concatenate([starts, [self.t[-1]]]))
            span = self.t[-1] - lifetime_s / 2
            flips, longest = len(change) / (span / lifetime_s), float(lengths.max()) / lifetime_s
        else:
            flips = longest = None
        # the lean: the adults' mean vote (R - L) / (R + L) over the run after half a lifetime, its size
        decided = (np.abs(sign) * self.adult).sum(axis=1)
        later = (self.t >= lifetime_s / 2) & (decided > 0)
        signed = float(np.mean(votes[later] / decided[later])) if later.any() else None
        lean = None if signed is None else abs(signed)
        # border share, per sample as in chains.population_metrics.domains, then averaged
        border = None
        if len(self.pairs):
            k, i, j = self.pairs.T
            differ = sign[k, i] != sign[k, j]
            _, which = np.unique(k, return_inverse=True)
            border = float(np.mean(np.bincount(which, weights=differ) / np.bincount(which)))
        return {"inherit": inherit, "flips": flips, "longest": longest, "lean": lean, "signed_lean": signed, "border": border}


def persistence(rows, null_runs: int = 1000) -> str:
    """Per group of runs: the binomial tests of inheritance against 0.5, and each measure against its null in which
    every agent's R and L are swapped with probability 1/2 (each agent keeps its own history, the agents' agreement
    with each other is broken)."""
    rng = np.random.default_rng(16)
    out = []
    groups = {}
    for r in rows:
        groups.setdefault((r["n"], r["m2_per_agent"], r["lifetime_min"], r["hours"], r["spawn"], experts_label(r)), []).append(r)
    for (n, m2, life_min, hours, spawn, ex), rs in groups.items():
        life = life_min * 60
        out.append(f"### {n} agents, {m2:g} m² each, lifetime {life_min:g} min, {hours:g} h, spawn {spawn}, experts {ex}: "
                   f"{len(rs)} runs (seeds {', '.join(str(r['seed']) for r in rs)})")
        inh = [r["inheritance"] for r in rs if r["inheritance"] is not None]
        above, below = sum(v > 0.5 for v in inh), sum(v < 0.5 for v in inh)
        out.append(f"- inheritance by run: {' '.join(fmt(v) for v in inh)}; mean {fmt(mean_of(inh))}")
        if above + below:
            test = stats.binomtest(above, above + below, 0.5, alternative="greater")
            out.append(f"- over runs: {above} of {above + below} above 0.5 (ties dropped), binomtest one-sided p = {test.pvalue:.3g}")
        k, total = map(sum, zip(*(inheritance_counts(r) for r in rs)))
        if total:
            test = stats.binomtest(k, total, 0.5, alternative="greater")
            ci = stats.binomtest(k, total, 0.5).proportion_ci(0.95)
            out.append(f"- agents pooled: {k} of {total} died with their birth majority ({k / total:.2f}, 95 % CI "
                       f"{ci.low:.2f}–{ci.high:.2f}), binomtest one-sided p = {test.pvalue:.3g} (agents of a run are not "
                       f"independent)")
        out.append(f"- last hour: majority share {fmt(mean_of(majority_share(r) for r in rs))}, domains "
                   f"{fmt(mean_of(r['domains'] for r in rs), 1)}, consensus reached in "
                   f"{sum(bool(r['consensus']) for r in rs)} of {len(rs)}")
        snaps = [Snapshots(r) for r in rs if r.get("snapshots")]
        if not snaps:
            out.append("")
            continue
        obs = [s.measures(np.ones(s.n_agents, dtype=np.int64), life) for s in snaps]
        null = [[s.measures(rng.choice(np.array([-1, 1]), s.n_agents), life) for _ in range(null_runs)] for s in snaps]
        # pooled inheritance: total matches over the runs against the same total with independent swaps in every run
        obs_total = sum(o["inherit"][0] for o in obs)
        null_total = np.sum([[m["inherit"][0] for m in nr] for nr in null], axis=0)
        n_inh = sum(o["inherit"][1] for o in obs)
        p = (1 + np.sum(null_total >= obs_total)) / (1 + null_runs)
        out.append(f"- inheritance from the samples: {obs_total} of {n_inh} "
                   f"({obs_total / n_inh if n_inh else float('nan'):.2f}); swap null mean "
                   f"{null_total.mean() / max(n_inh, 1):.2f} (95th percentile "
                   f"{np.quantile(null_total, 0.95) / max(n_inh, 1):.2f}); one-sided p = {p:.3g}")
        for name, label, side in (("flips", "majority flips per lifetime", "less"),
                                  ("longest", "longest spell of one majority, in lifetimes", "greater"),
                                  ("lean", "lean: |mean of (R - L) / (R + L)| of the adults over the run", "greater"),
                                  ("border", "border share, last hour", "less")):
            o = [x[name] for x in obs]
            if any(v is None for v in o):
                out.append(f"- {label}: undefined in some runs")
                continue
            z = np.array([[m[name] if m[name] is not None else np.nan for m in nr] for nr in null])
            stat, zstat = float(np.mean(o)), np.nanmean(z, axis=0)          # mean over runs, observed and per null draw
            p = (1 + np.sum(zstat <= stat if side == "less" else zstat >= stat)) / (1 + null_runs)
            # each run against its own null: beyond its 5 % (or 95 %) point on the tested side
            edge = np.nanquantile(z, 0.05 if side == "less" else 0.95, axis=1)
            beyond = sum((v < e) if side == "less" else (v > e) for v, e in zip(o, edge))
            out.append(f"- {label}: runs {' '.join(fmt(v) for v in o)} (mean {fmt(stat)}); swap null mean "
                       f"{fmt(float(np.mean(zstat)))} (5–95 %: {fmt(float(np.quantile(zstat, 0.05)))}–"
                       f"{fmt(float(np.quantile(zstat, 0.95)))}); one-sided p = {p:.3g}; runs beyond their own "
                       f"null's {'5' if side == 'less' else '95'} % point: {beyond} of {len(o)}")
            if name == "lean":
                out.append("  - the direction each run leans to: " + " ".join(
                    "R" if x["signed_lean"] > 0 else "L" for x in obs if x["signed_lean"] is not None))
        out.append("")
    return "\n".join(out)


def against_own_null(snaps: "Snapshots", life_s: float, rng, null_runs: int) -> dict:
    """A run's flips per lifetime over its own swap null's mean (below 1: a majority that holds longer than chance)
    and its lean minus its null's mean lean (above 0: leaning to one side more than chance)."""
    obs = snaps.measures(np.ones(snaps.n_agents, dtype=np.int64), life_s)
    null = [snaps.measures(rng.choice(np.array([-1, 1]), snaps.n_agents), life_s) for _ in range(null_runs)]
    def null_mean(name):
        values = [m[name] for m in null if m[name] is not None]
        return float(np.mean(values)) if values else None
    flips, lean = null_mean("flips"), null_mean("lean")
    return {"flips": obs["flips"] / flips if obs["flips"] is not None and flips else None,
            "lean": obs["lean"] - lean if obs["lean"] is not None and lean is not None else None}


def compare(rows, null_runs: int = 1000) -> str:
    """Spawn policies against each other, within each group of runs that differ only in the policy: each run's flips
    and lean measured against its own swap null (against_own_null), and the difference of the policies' means
    tested by permutation of the runs between them (scipy.stats.permutation_test, two-sided)."""
    rng = np.random.default_rng(17)
    groups = {}
    for r in rows:
        if r.get("snapshots"):
            key = (r["n"], r["m2_per_agent"], r["lifetime_min"], r["hours"], experts_label(r))
            groups.setdefault(key, {}).setdefault(r["spawn"], []).append(r)
    out = []
    for (n, m2, life_min, hours, ex), by_spawn in groups.items():
        if len(by_spawn) < 2:
            continue
        out.append(f"### {n} agents, {m2:g} m² each, lifetime {life_min:g} min, {hours:g} h, experts {ex}")
        per_run = {spawn: [against_own_null(Snapshots(r), life_min * 60, rng, null_runs) for r in rs]
                   for spawn, rs in sorted(by_spawn.items())}
        for name, label in (("flips", "majority flips per lifetime / the run's own null mean"),
                            ("lean", "lean minus the run's own null mean")):
            values = {spawn: [m[name] for m in ms if m[name] is not None] for spawn, ms in per_run.items()}
            out.append(f"- {label}: " + "; ".join(f"{spawn} {' '.join(fmt(v) for v in vs)} (mean {fmt(mean_of(vs))})"
                                                   for spawn, vs in values.items()))
            spawns = sorted(values)
            for i, a in enumerate(spawns):
                for b in spawns[i + 1:]:
                    if len(values[a]) < 2 or len(values[b]) < 2:
                        continue
                    test = stats.permutation_test((values[a], values[b]), lambda x, y: np.mean(x) - np.mean(y),
                                                  permutation_type="independent", alternative="two-sided",
                                                  n_resamples=9999, random_state=rng)
                    out.append(f"  - {a} − {b}: {fmt(float(test.statistic))}, permutation p = {test.pvalue:.3g} "
                               f"({len(values[a])} and {len(values[b])} runs)")
        out.append("")
    return "\n".join(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("analysis", choices=("cells", "persistence", "compare"))
    ap.add_argument("runs", nargs="+", help="JSON lines of bench/population_grid.py --jsonl")
    ap.add_argument("--csv", default=None, help="cells: also write every run's row here")
    ap.add_argument("--table", action="append", default=[],
                    help="cells: also a per-run markdown table of bench/population_grid.py (2 h, 1 m², 24 min lives)")
    ap.add_argument("--null-runs", type=int, default=1000)
    args = ap.parse_args()
    rows = [r for path in args.table for r in rows_from_table(path)] + [r for path in args.runs for r in read_jsonl(path)]
    if not rows:
        sys.exit(f"population_report: no runs in {', '.join(args.runs)}")
    analyses = {"cells": lambda: cells(rows, args.csv), "persistence": lambda: persistence(rows, args.null_runs),
                "compare": lambda: compare(rows, args.null_runs)}
    print(analyses[args.analysis]())


if __name__ == "__main__":
    main()
