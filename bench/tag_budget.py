"""Where the learning of the vat and of an isolated pair comes from: stimulus onsets, eligibility tags and DA.

    python bench/tag_budget.py                      # the one model, 20 vats and 20 pairs, first 3 minutes
    python bench/tag_budget.py --runs 40 --minutes 5
    python bench/tag_budget.py --pathways 50       # and where 12 minutes of pair learning end up, per weight
    python bench/tag_budget.py --pathways 50 --spec "brain.noise_signal_weights=initial"
    python bench/tag_budget.py --minutes 6 --phases 30   # each weight's change by stimulus phase and sign of d

Eq. 4.6 moves a weight by c * d: the tag c of the connection (Eq. 4.4, fed by co-activation at a change of
the input) times the dopamine d (Eq. 4.5). Per simulated minute of the first --minutes, averaged over the
runs (R rewarded in the vat, R and L experts alternating in the pairs, the rewarded pathway's input weight
w1x, x = 2 for R, 3 for L): stimulus onsets, the share of time under stimulus, ticks delivering DA > 0 and
< 0, the integral of d above and below zero, the mean tag of w1x, the mean of c * d on it, the change of w1x, and
the mean tags of w1x, of x's output weight and of x's inhibition of the other hidden node in the first second of a
stimulus and once it has been held for 2 s. With --pathways N: N isolated pairs learning for 12 minutes, the
learner's weights at the end on the rewarded pathway (w1x, wx-out, the inhibition of the other hidden node) and
on the other, and which weight reached w_max
first (bench/calibrate_pair.first_wmax) at what median time. With --phases N: N isolated pairs over --minutes,
each weight's change split by the learner's stimulus phase (its first second, held beyond 1 s, absent) and the
sign of d. --spec "brain.field=value,..." changes the brain of both parts. docs/model.md, decision 2, "Tags and DA in the vat and in a pair", reads the tables. Seeds: the search's
vat and pair seeds (bench/search_one_model.py).
"""
from __future__ import annotations

import argparse
import collections
import contextlib
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from calibrate_pair import first_wmax  # noqa: E402
from chains.pair import PairConfig, run_pairs  # noqa: E402
from chains.vat import VatConfig, run_vat  # noqa: E402
from controller.brain import Brain  # noqa: E402
from controller.params import BrainParams  # noqa: E402
from vat_readings import brain_of  # noqa: E402

VAT_SEED0, PAIR_SEED0 = 60_000, 61_000


@contextlib.contextmanager
def each_tick(row):
    """Brain.tick patched for the block: after every tick, ``row(state, proximity, da, before)`` is appended to the
    list the block gets (``before``: a copy of the weights before the tick)."""
    ticks, original = [], Brain.tick

    def tick(self, proximity, da):
        before = self.state.w.copy()
        events = original(self, proximity, da)
        ticks.append(row(self.state, proximity, da, before))
        return events

    Brain.tick = tick
    try:
        yield ticks
    finally:
        Brain.tick = original


def recording(post: np.ndarray | None = None):
    """Record every Brain.tick of the block: (tag, weight) of w1x per agent (x from ``post``, default node 2),
    d, the stimulus and the DA delivered, and the tags of x's output weight and of its inhibition of the other."""
    def row(s, proximity, da, _before):
        x = np.full(s.n_agents, 1) if post is None else post
        rows, out, other = np.arange(s.n_agents), x + 2, 3 - x     # node x's output node and the other hidden node
        return (s.c[rows, 0, x].copy(), s.w[rows, 0, x].copy(), s.d.copy(), np.asarray(proximity, bool).copy(),
                np.asarray(da, float).copy(), s.c[rows, x, out].copy(), s.c[rows, x, other].copy())
    return each_tick(row)


def ticks_since_onset(prox: np.ndarray) -> np.ndarray:
    """Per tick and agent: ticks since the stimulus began (1 on its first tick; 0: no stimulus)."""
    since = np.zeros(prox.shape)
    since[0] = prox[0]
    for j in range(1, len(prox)):
        since[j] = np.where(prox[j], since[j - 1] + 1, 0)
    return since


def budget(ticks, minutes: float, tick_s: float) -> dict:
    c, w, d, prox, da, c_out, c_other = (np.array([t[j] for t in ticks]) for j in range(7))
    since = ticks_since_onset(prox)
    first_s, held = (since >= 1) & (since <= round(1 / tick_s)), since > round(2 / tick_s)
    n = c.shape[1]
    per_min = lambda x: float(x) / minutes / n  # noqa: E731
    return {"onsets": per_min((prox[1:] & ~prox[:-1]).sum() + prox[0].sum()), "stimulus share": float(prox.mean()),
            "DA > 0 ticks": per_min((da > 0).sum()), "DA < 0 ticks": per_min((da < 0).sum()),
            "d above 0 (integral)": per_min(np.clip(d, 0, None).sum() * tick_s),
            "d below 0 (integral)": per_min(np.clip(d, None, 0).sum() * tick_s),
            "mean tag c1x": float(c.mean()), "mean c1x * d": float((c * d).mean()),
            "change of w1x": per_min((w[-1] - w[0]).sum()),
            **{f"mean tag {name}: first second of a stimulus / held over 2 s":
               f"{t[first_s].mean():.4f} / {t[held].mean():.4f}" if held.any() else "-"
               for name, t in (("c1x", c), ("cx-out", c_out), ("cx-other", c_other))}}


PHASE_WEIGHTS = ("w1x", "wx-out", "w1z", "wz-out", "|wzx| (onto x)", "|wxz| (from x)")


def weight_changes(x: np.ndarray):
    """Record every Brain.tick of the block: the change of the six weights of PHASE_WEIGHTS per agent (x the rewarded
    hidden node, z the other, magnitudes for the inhibitions), the stimulus and d after the tick."""
    z, rows = 3 - x, np.arange(len(x))

    def six(w):
        return np.stack([w[rows, 0, x], w[rows, x, x + 2], w[rows, 0, z], w[rows, z, z + 2],
                         np.abs(w[rows, z, x]), np.abs(w[rows, x, z])], 1)

    return each_tick(lambda s, proximity, _da, before: (six(s.w) - six(before), np.asarray(proximity, bool).copy(),
                                                        s.d.copy()))


def phases(runs: int, minutes: float, brain: BrainParams, tick_s: float) -> str:
    """Where each weight's change comes from in isolated pairs: the learner's stimulus phase (its first second,
    held beyond 1 s, absent) and the sign of d, summed over the first ``minutes`` and averaged per learner."""
    seeds = list(range(PAIR_SEED0, PAIR_SEED0 + runs))
    experts = ["R" if s % 2 == 0 else "L" for s in seeds]
    with weight_changes(np.array([1 if e == "R" else 2 for e in experts])) as ticks:
        run_pairs(seeds, experts, PairConfig(t_learn_s=minutes * 60), brain)
    dw, prox, d = (np.array([t[j] for t in ticks]) for j in range(3))
    since = ticks_since_onset(prox)
    second = round(1 / tick_s)
    where = {"first second": (since >= 1) & (since <= second), "held > 1 s": since > second, "no stimulus": since == 0}
    rows = [f"| {runs} pairs, first {minutes:g} min: change per learner | " + " | ".join(PHASE_WEIGHTS) + " |",
            "|---" * (len(PHASE_WEIGHTS) + 1) + "|"]
    for phase, m in where.items():
        for sign, ms in (("d > 0", d > 0), ("d < 0", d < 0)):
            total = (dw * (m & ms)[:, :, None]).sum(axis=(0, 1)) / runs
            rows.append(f"| {phase}, {sign} | " + " | ".join(f"{v:+.2f}" for v in total) + " |")
    rows.append("| total | " + " | ".join(f"{v:+.2f}" for v in dw.sum(axis=(0, 1)) / runs) + " |")
    return "\n".join(rows)


def pathways(runs: int, brain: BrainParams) -> str:
    """The learners' weights after 12 minutes with an expert, rewarded pathway against the other."""
    seeds = list(range(PAIR_SEED0, PAIR_SEED0 + runs))
    done, _ = run_pairs(seeds, ["R" if s % 2 == 0 else "L" for s in seeds], PairConfig(t_learn_s=720.0), brain)
    right, left = (0, 1, 3, 1, 2), (0, 2, 4, 2, 1)   # w12, w24, w23 / w13, w35, w32 (pre, post indices)

    def weights(w, nodes):
        a, h, o, p, q = nodes
        return w[a, h], w[h, o], w[p, q]

    own = np.array([weights(r.final_weights, right if r.expert == "R" else left) for r in done])
    other = np.array([weights(r.final_weights, left if r.expert == "R" else right) for r in done])
    firsts = [first_wmax(r, brain.w_max) for r in done]
    counts = collections.Counter(name or "none" for name, _ in firsts)
    times = [t for _, t in firsts if t is not None]
    rows = ["| after 12 min, %d pairs | input w1x | output wx-out | inhibition of the other hidden node |" % runs,
            "|---|---|---|---|",
            "| rewarded pathway | %.2f | %.2f | %.2f |" % tuple(own.mean(axis=0)),
            "| other pathway | %.2f | %.2f | %.2f |" % tuple(other.mean(axis=0)),
            "",
            "first weight at w_max: " + ", ".join(f"{k} {v}" for k, v in counts.most_common())
            + (f"; median {np.median(times):.1f} min" if times else "")]
    return "\n".join(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=int, default=20)
    parser.add_argument("--minutes", type=float, default=3.0)
    parser.add_argument("--pathways", type=int, default=0, metavar="N",
                        help="also N 12-minute pairs: where their learning ends up, per weight")
    parser.add_argument("--spec", default="", help='"brain.field=value,..." (default: the one model)')
    parser.add_argument("--phases", type=int, default=0, metavar="N",
                        help="also N isolated pairs over --minutes: each weight's change by stimulus phase and "
                             "sign of d")
    args = parser.parse_args()
    if args.runs < 1 or args.pathways < 0 or args.phases < 0:
        parser.error("--runs must be at least 1, --pathways and --phases at least 0")
    brain = brain_of(args.spec)
    tick_s = brain.tick_s
    ticks_per_run = args.minutes * 60 / tick_s
    if not (args.minutes > 0 and abs(ticks_per_run - round(ticks_per_run)) < 1e-6):
        parser.error(f"--minutes {args.minutes}: a positive whole number of {tick_s} s control ticks")
    with recording() as ticks:
        run_vat(range(VAT_SEED0, VAT_SEED0 + args.runs), ["R"] * args.runs, VatConfig(minutes=args.minutes), brain)
    rows = {"vat (R rewarded)": budget(ticks, args.minutes, tick_s)}
    seeds = list(range(PAIR_SEED0, PAIR_SEED0 + args.runs))
    experts = ["R" if s % 2 == 0 else "L" for s in seeds]
    with recording(np.array([1 if e == "R" else 2 for e in experts])) as ticks:
        run_pairs(seeds, experts, PairConfig(t_learn_s=args.minutes * 60), brain)
    rows["isolated pair (learner)"] = budget(ticks, args.minutes, tick_s)
    names = list(next(iter(rows.values())))
    print("| per minute, first %g min, %d runs | " % (args.minutes, args.runs) + " | ".join(rows) + " | pair / vat |")
    print("|---|---|---|---|")
    for name in names:
        a, b = (rows[r][name] for r in rows)
        if isinstance(a, str):
            print(f"| {name} | {a} | {b} | - |")
            continue
        ratio = f"{b / a:.2f}" if a else "-"
        print(f"| {name} | {a:.4g} | {b:.4g} | {ratio} |")
    if args.phases:
        print()
        print(phases(args.phases, args.minutes, brain, tick_s))
    if args.pathways:
        print()
        print(pathways(args.pathways, brain))


if __name__ == "__main__":
    main()
