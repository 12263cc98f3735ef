"""Random search over the open constants for a joint fit of the isolated pairs and emergence.

    python bench/search_joint.py --trials 150 --rng 1 --out /tmp/search1.jsonl

Each trial draws one setting (ranges below; every constant the thesis leaves open and that the pair
calibration touched: noise, T_dy, the reward server's dance reading, the action module's dance and
walk), measures it with bench/calibrate_emergence.py's `evaluate` on small screening sizes, scores
it against the thesis (pairs 0.65 / 0.78 / 0.95 / 0.99 at 5 / 7 / 10 / 12 min; emergence first 8,
median 22, last 47 min, all discovered) and appends one JSON line. Settings whose expert pairs no longer dance when alike
and crash when opposite (first outcome, 50 episodes each, < 95%) are rejected before measuring.
Screening only: a setting worth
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

from calibrate_emergence import THESIS_PAIRS, build, evaluate  # noqa: E402
from chains.pair import PairConfig, run_pairs  # noqa: E402


RANGES = {   # "wide": the first round; "focused": around its best settings that kept the task
    "wide": dict(noise=(0.06, 0.2), corr=[0.0, 0.0, 0.5, 1.0, 2.0], dy=(0.04, 0.075), repeat=[0.1, 0.1, 0.2],
                 speed=(0.04, 0.06), orbit=(0.08, 0.12), gb=(1.2, 2.0), gd=(1.0, 2.0), walk=(0.03, 0.045),
                 recovery=[0.6, 0.8, 1.0, 1.2]),
    "focused": dict(noise=(0.1, 0.2), corr=[0.0, 0.0, 0.5, 1.0], dy=(0.05, 0.075), repeat=[0.1, 0.15, 0.2],
                    speed=(0.04, 0.05), orbit=(0.09, 0.12), gb=(1.4, 2.0), gd=(1.2, 1.9), walk=(0.035, 0.045),
                    recovery=[0.8, 1.0]),
}


def draw(rng: random.Random, ranges: dict) -> dict:
    window = rng.choice([0.6, 0.8, 1.0])
    u = lambda key, digits=4: round(rng.uniform(*ranges[key]), digits)  # noqa: E731
    return {
        "brain.noise_reference_power": round(math.exp(rng.uniform(*map(math.log, ranges["noise"]))), 4),
        "brain.noise_correlation_s": rng.choice(ranges["corr"]),
        "brain.dy_time_unit_s": u("dy"),
        "task.repeat_dance_s": rng.choice(ranges["repeat"]),
        "task.dance_window_s": window,
        "task.dance_bearing_deg": round(20.0 * window / 0.6, 1),
        "task.dance_heading_deg": round(10.0 * window / 0.6, 1),
        "action.dance_speed": u("speed"),
        "action.dance_orbit_radius": u("orbit"),
        "action.gain_bearing": u("gb", 3),
        "action.gain_distance": u("gd", 3),
        "action.walk_speed": u("walk"),
        "action.recovery_s": rng.choice(ranges["recovery"]),
    }


def keeps_the_task(overrides: dict, n: int = 50) -> dict:
    """Share of first outcomes as the task says (same direction: dance; opposite: crash) for expert pairs."""
    task, brain, action = build(overrides)
    config = PairConfig(t_learn_s=15.0, task=task, action=action)
    out = {}
    for a, b, want in (("R", "R", "dance"), ("L", "L", "dance"), ("R", "L", "crash"), ("L", "R", "crash")):
        runs, _ = run_pairs(range(500, 500 + n), [a] * n, config, brain, partners=[b] * n)
        out[a + b] = sum(bool(r.outcomes) and r.outcomes[0][2] == want for r in runs) / n
    return out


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
    parser.add_argument("--ranges", choices=sorted(RANGES), default="wide")
    parser.add_argument("--out", required=True)
    args = parser.parse_args()
    rng = random.Random(args.rng)
    with open(args.out, "a") as f:
        for _ in range(args.trials):
            overrides = draw(rng, RANGES[args.ranges])
            task_ok = keeps_the_task(overrides)
            if min(task_ok.values()) < 0.95:
                f.write(json.dumps({"overrides": overrides, "task": task_ok, "rejected": "task"}) + "\n")
                continue
            r = evaluate(overrides, args.pairs, args.emergence, 0, 0, 1000, 2000)
            p, e = score(r)
            f.write(json.dumps({"overrides": overrides, "pairs": r["pairs"], "emergence": r["emergence"],
                                "score_pairs": p, "score_emergence": e, "task": task_ok}) + "\n")
            f.flush()


if __name__ == "__main__":
    main()
