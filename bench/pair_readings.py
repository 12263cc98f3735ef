"""Isolated pairs under one reading: success at 5/7/10/12 min, responses a minute, the first weight at w_max.

Also the first excitatory weight at +w_max (the one model's freeze of Eq. 4.6): input or output, on the expert's
pathway or the other, when, and the gap between the two input weights at that moment.

    python bench/pair_readings.py                                   # the one model, 40 pairs (search seeds)
    python bench/pair_readings.py --spec "task.da_latch=false,brain.dy_time_unit_s=0.06"
    python bench/pair_readings.py --flicker 0.05 --spec "brain.dy_time_unit_s=0.025"
    python bench/pair_readings.py --flicker 0.05 --spec "brain.dy_time_unit_s=0.025" --objective

--spec "group.field=value,..." overrides the brain (brain.*) or the observer's task (task.*) of the one model.
--flicker P is a diagnostic, not a reading of the model: every control tick, each robot's detection (the
rolling-mean threshold of controller/proximity.py) drops out with probability P, so the input node's stimulus
breaks for a tick and the locked behaviour is released and chosen again: the thesis's "sensor noise ... already
present in the input node" (§4.1.1) read as flicker of the detection. Its draws come from one generator per
batch (seeded by --flicker-seed), so they depend on the batch, not on each robot's seed. --objective also runs
the one-model search's objective (bench/search_one_model.evaluate: 10 vats, 50 isolated and 60 naive pairs, 20
pairs per Fig. 6.3 condition, no chains) under the same reading. Seeds: the search's (never a reported set).
Evidence for docs/model.md, decision 2, "What holds the pair learners back".
"""
from __future__ import annotations

import argparse
import collections
import contextlib
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import controller.agent as agent_module  # noqa: E402
from calibrate_emergence import build  # noqa: E402
from calibrate_pair import first_wmax, parse_spec, success_at  # noqa: E402
from chains.pair import PairConfig, run_pairs  # noqa: E402
from controller.proximity import ProximityFilter  # noqa: E402

PAIR_SEED0 = 61_000
MINUTES = (5, 7, 10, 12)


@contextlib.contextmanager
def flicker(p: float, seed: int):
    """Every Agents built inside the block detects through a filter whose detections drop out with probability p."""
    root = np.random.SeedSequence(seed)

    class Flickering(ProximityFilter):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            self._rng = np.random.default_rng(root.spawn(1)[0])     # the next child: one stream per filter

        def update(self, raw) -> np.ndarray:
            detected = super().update(raw)
            return detected & (self._rng.random(detected.shape) >= p)

    original = agent_module.ProximityFilter
    agent_module.ProximityFilter = Flickering if p > 0 else original
    try:
        yield
    finally:
        agent_module.ProximityFilter = original


def reading(spec: str):
    """The one model's brain and task with the --spec overrides."""
    if spec and not all("=" in item for item in spec.split(",") if item.strip()):
        raise SystemExit(f"pair_readings.py: --spec {spec!r}: not field=value pairs separated by commas")
    overrides = parse_spec(spec) if spec else {}
    bad = [k for k in overrides if not k.startswith(("brain.", "task."))]
    if bad:
        raise SystemExit(f"pair_readings.py: --spec: only brain.* and task.* overrides apply, got {', '.join(bad)}")
    try:
        task, brain, _ = build(overrides)
    except (TypeError, ValueError) as exc:
        raise SystemExit(f"pair_readings.py: --spec {spec!r}: {exc}") from None
    return overrides, brain, task


def first_excitatory(run, w_max: float):
    """The learner's first excitatory weight at +w_max (the one model's freeze), when (min), and the input weight
    of the expert's pathway minus the other's then; None if none got there."""
    x = 1 if run.expert == "R" else 2
    for (t, _), w in zip(run.episode_success, run.episode_weights):
        hit = [(name, w[i, j]) for name, i, j in (("input", 0, x), ("input", 0, 3 - x), ("output", x, x + 2),
                                                 ("output", 3 - x, 5 - x)) if w[i, j] >= w_max - 1e-9]
        if hit:
            own = hit[0][0] + (" (expert's pathway)" if w[0, x] >= w_max - 1e-9 or w[x, x + 2] >= w_max - 1e-9
                               else " (other pathway)")
            return own, t / 60, w[0, x] - w[0, 3 - x]
    return None


def pairs(runs: int, brain, task) -> str:
    seeds = list(range(PAIR_SEED0, PAIR_SEED0 + runs))
    done, _ = run_pairs(seeds, ["R" if s % 2 == 0 else "L" for s in seeds], PairConfig(t_learn_s=720.0, task=task),
                        brain)
    success = [np.mean([0.0 if math.isnan(v) else v for v in (success_at(r, m * 60) for r in done)]) for m in MINUTES]
    firsts = [first_wmax(r, brain.w_max) for r in done]
    counts = collections.Counter(name or "none" for name, _ in firsts)
    times = [t for _, t in firsts if t is not None]
    per_min = np.mean([len(r.responses) for r in done]) / 12
    frozen = [f for f in (first_excitatory(r, brain.w_max) for r in done) if f is not None]
    kinds = collections.Counter(name for name, _, _ in frozen)
    return (" / ".join(f"{v:.2f}" for v in success) + f" | {per_min:.1f} | "
            + ", ".join(f"{k} {v}" for k, v in counts.most_common())
            + (f"; median {np.median(times):.1f} min" if times else "") + " | "
            + (", ".join(f"{k} {v}" for k, v in kinds.most_common())
               + f"; median {np.median([t for _, t, _ in frozen]):.1f} min, "
                 f"input gap {np.mean([g for _, _, g in frozen]):.2f}" if frozen else "none"))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--spec", default="",
                        help='"brain.field=value,task.field=value,..." (default: the one model)')
    parser.add_argument("--flicker", type=float, default=0.0, metavar="P",
                        help="detection dropout per tick (diagnostic)")
    parser.add_argument("--flicker-seed", type=int, default=0)
    parser.add_argument("--runs", type=int, default=40)
    parser.add_argument("--objective", action="store_true", help="also the search's objective under this reading")
    args = parser.parse_args()
    if args.runs < 1:
        parser.error("--runs must be at least 1")
    if not 0.0 <= args.flicker < 1.0:
        parser.error(f"--flicker {args.flicker}: a probability in [0, 1)")
    overrides, brain, task = reading(args.spec)
    label = (args.spec or "(the one model)") + (f", flicker {args.flicker:g}" if args.flicker else "")
    print(f"| reading | pairs 5 / 7 / 10 / 12 min ({args.runs}) | responses a minute | first weight at w_max | "
          "first excitatory weight at +w_max (the one model's freeze): which, when, input-weight gap then |")
    print("|---|---|---|---|---|")
    with flicker(args.flicker, args.flicker_seed):
        print(f"| {label} | {pairs(args.runs, brain, task)} |", flush=True)
        if args.objective:
            from search_one_model import evaluate, search_sizes
            r = evaluate(overrides, sizes={**search_sizes(), "emergence": 60, "pairs": 50})
            f62 = r["fig62"]
            print(f"\nobjective {r['ll_total']:.1f} (vat {r['ll']['vat']:.1f} / pairs {r['ll']['pairs']:.1f} / "
                  f"6.2 {r['ll']['fig62']:.1f} / 6.3 {r['ll']['fig63']:.1f}); vat {r['vat']['full']}/10 at 100 %, "
                  f"t_wmax {r['vat']['median_t_wmax_min']:.1f} min; pairs "
                  + " / ".join(f"{v:.2f}" for v in r["pairs"].values())
                  + f"; Fig. 6.2 {f62['found']}/{f62['n']}, first / median / last {f62['first']:.1f} / "
                    f"{f62['median']:.1f} / {f62['last']:.1f}; Fig. 6.3 found "
                  + ", ".join(str(c["found"]) for c in r["fig63"])
                  + f"; mechanism {'holds' if r['mechanism']['holds'] else 'fails'}"
                    f" (crash / dance {r['mechanism']['crash_to_dance']:.2f})")


if __name__ == "__main__":
    main()
