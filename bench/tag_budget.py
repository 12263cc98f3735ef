"""Where the learning of the vat and of an isolated pair comes from: stimulus onsets, eligibility tags and DA.

    python bench/tag_budget.py                      # the one model, 20 vats and 20 pairs, first 3 minutes
    python bench/tag_budget.py --runs 40 --minutes 5

Eq. 4.6 moves a weight by c * d: the tag c of the connection (Eq. 4.4, fed by co-activation at a change of
the input) times the dopamine d (Eq. 4.5). Per simulated minute of the first --minutes, averaged over the
runs (R rewarded in the vat, R and L experts alternating in the pairs, the rewarded pathway's input weight
w1x, x = 2 for R, 3 for L): stimulus onsets, the share of time under stimulus, ticks delivering DA > 0 and
< 0, the integral of d above and below zero, the mean tag of w1x, the mean of c * d on it, and the change of
w1x. docs/model.md, decision 2, "Tags and DA in the vat and in a pair", reads the table. Seeds: the search's
vat and pair seeds (bench/search_one_model.py).
"""
from __future__ import annotations

import argparse
import contextlib
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from chains.pair import PairConfig, run_pairs  # noqa: E402
from chains.vat import VatConfig, run_vat  # noqa: E402
from controller.brain import Brain  # noqa: E402

VAT_SEED0, PAIR_SEED0 = 60_000, 61_000


@contextlib.contextmanager
def recording(post: np.ndarray | None = None):
    """Record every Brain.tick of the block: (tag, weight) of w1x per agent (x from ``post``, default node 2),
    d, the stimulus and the DA delivered."""
    ticks, original = [], Brain.tick

    def tick(self, proximity, da):
        events = original(self, proximity, da)
        s = self.state
        x = np.full(s.n_agents, 1) if post is None else post
        rows = np.arange(s.n_agents)
        ticks.append((s.c[rows, 0, x].copy(), s.w[rows, 0, x].copy(), s.d.copy(), np.asarray(proximity, bool).copy(),
                      np.asarray(da, float).copy()))
        return events

    Brain.tick = tick
    try:
        yield ticks
    finally:
        Brain.tick = original


def budget(ticks, minutes: float, tick_s: float) -> dict:
    c, w, d, prox, da = (np.array([t[k] for t in ticks]) for k in range(5))
    k = round(minutes * 60 / tick_s)
    c, w, d, prox, da = c[:k], w[:k], d[:k], prox[:k], da[:k]
    n = c.shape[1]
    per_min = lambda x: float(x) / minutes / n  # noqa: E731
    return {"onsets": per_min((prox[1:] & ~prox[:-1]).sum() + prox[0].sum()), "stimulus share": float(prox.mean()),
            "DA > 0 ticks": per_min((da > 0).sum()), "DA < 0 ticks": per_min((da < 0).sum()),
            "d above 0 (integral)": per_min(np.clip(d, 0, None).sum() * tick_s),
            "d below 0 (integral)": per_min(np.clip(d, None, 0).sum() * tick_s),
            "mean tag c1x": float(c.mean()), "mean c1x * d": float((c * d).mean()),
            "change of w1x": per_min((w[-1] - w[0]).sum())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=int, default=20)
    parser.add_argument("--minutes", type=float, default=3.0)
    args = parser.parse_args()
    if args.runs < 1 or not args.minutes > 0:
        parser.error("--runs must be at least 1 and --minutes above 0")
    tick_s = 0.1
    with recording() as ticks:
        run_vat(range(VAT_SEED0, VAT_SEED0 + args.runs), ["R"] * args.runs, VatConfig(minutes=args.minutes))
    rows = {"vat (R rewarded)": budget(ticks, args.minutes, tick_s)}
    seeds = list(range(PAIR_SEED0, PAIR_SEED0 + args.runs))
    experts = ["R" if s % 2 == 0 else "L" for s in seeds]
    with recording(np.array([1 if e == "R" else 2 for e in experts])) as ticks:
        run_pairs(seeds, experts, PairConfig(t_learn_s=args.minutes * 60))
    rows["isolated pair (learner)"] = budget(ticks, args.minutes, tick_s)
    names = list(next(iter(rows.values())))
    print("| per minute, first %g min, %d runs | " % (args.minutes, args.runs) + " | ".join(rows) + " | pair / vat |")
    print("|---|---|---|---|")
    for name in names:
        a, b = (rows[r][name] for r in rows)
        ratio = f"{b / a:.2f}" if a else "-"
        print(f"| {name} | {a:.4g} | {b:.4g} | {ratio} |")


if __name__ == "__main__":
    main()
