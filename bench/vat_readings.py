"""The vat (thesis §4.1.3) under the embodied experiments' brain readings: why a reading passes or fails it.

    python bench/vat_readings.py --spec "" --spec "brain.weight_rule=signed"
    python bench/vat_readings.py --runs 20 --spec "brain.noise_reference=input,brain.snr_db=26,brain.dy_time_unit_s=0.025"

Each spec is a set of "brain.field=value" overrides on PAIR_BRAIN (chains.pair), the brain every embodied experiment
and bench/search_one_model.py start from; the spec "vat" is the vat's own default BrainParams(). Per spec, 10-minute
vats rewarding R on the search's vat seeds (60000 on): runs at 100 % R in the last minute, the mean R and null
shares in the last minute, the median time the first weight reaches w_max and which weight it was, and the mean
final weights (the signed rule's failure shows there: w23, w32 turned excitatory), and w13 with the median time to w_max
apart for the runs below 100 % and at 100 % (docs/model.md, decision 1: why the last minute misses). One markdown
row per spec.
"""
from __future__ import annotations

import argparse
import collections
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from calibrate_pair import parse_spec  # noqa: E402
from chains.metrics import response_rates  # noqa: E402
from chains.pair import PAIR_BRAIN  # noqa: E402
from chains.vat import VatConfig, run_vat  # noqa: E402
from controller.params import BrainParams  # noqa: E402

SEED0 = 60_000          # bench/search_one_model.py's vat seeds
WEIGHTS = (("w12", 0, 1), ("w13", 0, 2), ("w24", 1, 3), ("w35", 2, 4), ("w23", 1, 2), ("w32", 2, 1))


def brain_of(spec: str) -> BrainParams:
    if spec.strip() == "vat":
        return BrainParams()
    try:
        overrides = parse_spec(spec)
    except ValueError:
        raise SystemExit(f"{Path(sys.argv[0]).name}: spec {spec!r}: not field=value pairs separated by commas") from None
    bad = [k for k in overrides if not k.startswith("brain.")]
    if bad:
        raise SystemExit(f"{Path(sys.argv[0]).name}: only brain.* overrides apply here, got {', '.join(bad)}")
    try:
        return PAIR_BRAIN.replace(**{k.split(".", 1)[1]: v for k, v in overrides.items()})
    except (TypeError, ValueError) as exc:
        raise SystemExit(f"{Path(sys.argv[0]).name}: spec {spec!r}: {exc}") from None


def row(spec: str, runs: int, seed0: int) -> str:
    brain = brain_of(spec)
    vats, _ = run_vat(range(seed0, seed0 + runs), ["R"] * runs, VatConfig(minutes=10), brain)
    rates = [response_rates(r.responses, 540, 600) for r in vats]
    t_wmax = [r.t_wmax_s / 60 for r in vats if r.t_wmax_s is not None]
    first = collections.Counter(r.first_wmax_weight or "none" for r in vats)
    final = np.mean([r.final_weights for r in vats], axis=0)
    full = [x["R"] == 1.0 for x in rates]

    def w13_t(runs_kept):  # the unrewarded pathway's weight and the time to w_max of a group of runs
        w = [r.final_weights[0, 2] for r in runs_kept]
        t = [r.t_wmax_s / 60 for r in runs_kept if r.t_wmax_s is not None]
        return f"{np.mean(w):.2f}, {np.median(t):.1f}" if w and t else "-"
    cells = [spec or "(PAIR_BRAIN)", f"{sum(full)}/{runs}",
             f"{np.mean([x['R'] for x in rates]):.2f}", f"{np.mean([x.get('N', 0.0) for x in rates]):.2f}",
             f"{np.median(t_wmax):.1f} ({len(t_wmax)})" if t_wmax else "- (0)",
             ", ".join(f"{k} {v}" for k, v in first.most_common())]
    cells += [f"{final[i, j]:.1f}" for _, i, j in WEIGHTS]
    cells += [f"{w13_t([r for r, f in zip(vats, full) if not f])} / {w13_t([r for r, f in zip(vats, full) if f])}"]
    return "| " + " | ".join(cells) + " |"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--spec", action="append", default=[], help='"brain.field=value,..." or "vat" (repeatable)')
    parser.add_argument("--runs", type=int, default=10, help="vat runs per spec (default 10)")
    parser.add_argument("--seed0", type=int, default=SEED0)
    args = parser.parse_args()
    print("| brain | 100 % R, last min | R, last min | null, last min | median t_wmax (reached) | first at w_max | "
          + " | ".join(name for name, _, _ in WEIGHTS) + " | w13, median t_wmax: runs below 100 % / at 100 % |")
    print("|---" * (7 + len(WEIGHTS)) + "|")
    for spec in args.spec or [""]:
        print(row(spec, args.runs, args.seed0), flush=True)


if __name__ == "__main__":
    main()
