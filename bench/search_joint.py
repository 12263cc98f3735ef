"""Random search over the open constants for a joint fit of the isolated pairs and emergence.

    python bench/search_joint.py --trials 150 --rng 1 --out /tmp/search1.jsonl

Each trial draws one setting (ranges below; every constant the thesis leaves open and that the pair
calibration touched: noise, T_dy, the reward server's dance reading, the action module's dance and
walk), measures it with bench/calibrate_emergence.py's `evaluate` on small screening sizes, scores
it against the thesis (pairs 0.65 / 0.78 / 0.95 / 0.99 at 5 / 7 / 10 / 12 min; emergence first 8,
median 22, last 47 min, all discovered) and appends one JSON line. Screening only: a setting worth
keeping must then be measured at full size on fresh seeds, with the expert sanity check and Fig. 6.3.
"""
from __future__ import annotations

import argparse
import json
import math
import random
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from calibrate_emergence import THESIS_PAIRS, evaluate  # noqa: E402


def draw(rng: random.Random) -> dict:
    window = rng.choice([0.6, 0.8, 1.0])
    return {
        "brain.noise_reference_power": round(math.exp(rng.uniform(math.log(0.06), math.log(0.2))), 4),
        "brain.noise_correlation_s": rng.choice([0.0, 0.0, 0.5, 1.0, 2.0]),
        "brain.dy_time_unit_s": round(rng.uniform(0.04, 0.075), 4),
        "task.repeat_dance_s": rng.choice([0.1, 0.1, 0.2]),
        "task.dance_window_s": window,
        "task.dance_bearing_deg": round(20.0 * window / 0.6, 1),
        "task.dance_heading_deg": round(10.0 * window / 0.6, 1),
        "action.dance_speed": round(rng.uniform(0.04, 0.06), 4),
        "action.dance_orbit_radius": round(rng.uniform(0.08, 0.12), 4),
        "action.gain_bearing": round(rng.uniform(1.2, 2.0), 3),
        "action.gain_distance": round(rng.uniform(1.0, 2.0), 3),
        "action.walk_speed": round(rng.uniform(0.03, 0.045), 4),
        "action.recovery_s": rng.choice([0.6, 0.8, 1.0, 1.2]),
    }


def score(r: dict) -> tuple[float, float]:
    pairs = sum(((r["pairs"][m][0] - v) / 0.04) ** 2 for m, v in THESIS_PAIRS.items())
    e = r["emergence"]
    minutes = lambda t: 60.0 if t is None else t / 60  # noqa: E731
    emergence = (((minutes(e["first"]) - 8) / 2.5) ** 2 + ((minutes(e["median"]) - 22) / 3) ** 2
                 + ((minutes(e["last"]) - 47) / 6) ** 2 + 4.0 * (e["n"] - e["found"]))
    return pairs, emergence


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--trials", type=int, default=100)
    parser.add_argument("--rng", type=int, default=0)
    parser.add_argument("--pairs", type=int, default=30)
    parser.add_argument("--emergence", type=int, default=40)
    parser.add_argument("--out", required=True)
    args = parser.parse_args()
    rng = random.Random(args.rng)
    with open(args.out, "a") as f:
        for _ in range(args.trials):
            overrides = draw(rng)
            r = evaluate(overrides, args.pairs, args.emergence, 0, 0, 1000, 2000)
            p, e = score(r)
            f.write(json.dumps({"overrides": overrides, "pairs": r["pairs"], "emergence": r["emergence"],
                                "score_pairs": p, "score_emergence": e}) + "\n")
            f.flush()


if __name__ == "__main__":
    main()
