"""What a lab does to pair learning, one effect at a time, in the in-process simulator.

    python bench/lab_effects.py                 # 100 learner-R-expert pairs x 10 min per effect (~1 min each)
    python bench/lab_effects.py --runs 30 --effects base,latency_20ms

A lab run differs from the simulated one in a few ways: a wheel command lands some time after
the IR reading it answers (sensorimotor latency), episodes start from a homing reset instead of
an exact teleport, and the observer judges tracked poses (late and noisy). Each effect is put
into the simulator alone (a SimBackend subclass, passed to run_pairs as its world) to see what it
costs the learners. The physics runs at 10 ms so that latencies need not be multiples of the
simulator's 50 ms step; "base" at 10 ms is the reference. Evidence for docs/reproduction.md,
"Lab dry run". A script, not a test.
"""
from __future__ import annotations

import argparse
import math
import sys
from collections import Counter, deque
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from chains.pair import PairConfig, run_pairs  # noqa: E402
from sim_backend.backend import SimBackend  # noqa: E402

PHYSICS_DT_S = 0.01


class LabLikeSim(SimBackend):
    """A simulator with lab imperfections: commands applied ``latency_s`` late, placements off by up
    to ``place_xy_m`` / ``place_deg`` (uniform), poses seen ``pose_lag_ticks`` late with
    ``pose_noise_m`` (and 10x that in rad) of Gaussian noise."""

    def __init__(self, seeds, arena_size, latency_s=0.0, place_xy_m=0.0, place_deg=0.0, pose_lag_ticks=0,
                 pose_noise_m=0.0, seed=12345):
        super().__init__(n_arenas=len(seeds), robots_per_arena=2, arena_size=arena_size, arena_seeds=list(seeds),
                         physics_dt=PHYSICS_DT_S)
        self.latency_s, self.place_xy_m, self.place_rad = latency_s, place_xy_m, math.radians(place_deg)
        self.pose_noise_m = pose_noise_m
        self._seen = deque(maxlen=pose_lag_ticks + 1)
        self._pending = None
        self._rng = np.random.default_rng(seed)

    def _apply_wheel_speeds(self, speeds):
        if self.latency_s > 0:
            self._pending = speeds.copy()
        else:
            super()._apply_wheel_speeds(speeds)

    def stop(self):                                  # the episode resets: stopped at once
        self._pending = None
        super()._apply_wheel_speeds(np.zeros((self.n_robots, 2)))

    def advance(self, dt):
        if self._pending is not None:
            super().advance(self.latency_s)
            super()._apply_wheel_speeds(self._pending)
            self._pending = None
            dt -= self.latency_s
        super().advance(round(dt, 9))

    def place(self, robot, pose):
        error = self._rng.uniform(-1, 1, 3) * (self.place_xy_m, self.place_xy_m, self.place_rad)
        super().place(robot, tuple(np.add(pose, error)))
        self._seen.clear()

    def poses(self):
        p = super().poses().copy()
        if self.pose_noise_m:
            p[:, :2] += self._rng.normal(0, self.pose_noise_m, (len(p), 2))
            p[:, 2] += self._rng.normal(0, 10 * self.pose_noise_m, len(p))
        self._seen.append(p)
        return self._seen[0]


EFFECTS = {
    "base": {},
    "latency_10ms": {"latency_s": 0.01},
    "latency_20ms": {"latency_s": 0.02},
    "latency_30ms": {"latency_s": 0.03},
    "latency_50ms": {"latency_s": 0.05},
    "latency_70ms": {"latency_s": 0.07},
    "latency_100ms": {"latency_s": 0.1},
    "start_1cm_7deg": {"place_xy_m": 0.01, "place_deg": 7.0},
    "poses_1_tick_late": {"pose_lag_ticks": 1},
    "poses_2_ticks_late": {"pose_lag_ticks": 2},
    "poses_2mm_noise": {"pose_noise_m": 0.002},
}


def measure(seeds, effect: dict, t_learn_s: float) -> dict:
    config = PairConfig(t_learn_s=t_learn_s)
    return figures(seeds, LabLikeSim(seeds, config.arena_size, **effect), config)


def figures(seeds, world, config: PairConfig) -> dict:
    """Learner-R-expert pairs in ``world``: mean and sd of final success, dance ticks, crashes, nulls."""
    runs, _ = run_pairs(seeds, ["R"] * len(seeds), config, world=world)
    outcomes = Counter(k for r in runs for _, _, k, _ in r.outcomes)
    success = [r.final_success for r in runs if r.final_success is not None]
    return {"mean": float(np.mean(success)), "sd": float(np.std(success)), "dance_ticks": outcomes["dance"],
            "crashes": outcomes["crash"], "nulls": sum(x == "N" for r in runs for _, _, x in r.responses)}


def parsed_args(doc: str, runs: int, t_learn_min: float, option: str, choices) -> tuple:
    """The command line of a bench that measures pairs under named conditions: (args, seeds)."""
    parser = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=int, default=runs)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--t-learn-min", type=float, default=t_learn_min)
    parser.add_argument(f"--{option}", default=",".join(choices))
    args = parser.parse_args()
    unknown = [n for n in getattr(args, option).split(",") if n not in choices]
    if unknown:
        parser.error(f"--{option}: unknown {', '.join(map(repr, unknown))}; choose from {', '.join(choices)}")
    return args, list(range(args.seed, args.seed + args.runs))


def main() -> None:
    args, seeds = parsed_args(__doc__, 100, 10.0, "effects", EFFECTS)
    print(f"| effect ({args.runs} pairs x {args.t_learn_min:g} min, seeds {seeds[0]}-{seeds[-1]}) "
          "| mean final success | sd | reward ticks | crashes | learner nulls |")
    print("|---|---|---|---|---|---|")
    for name in args.effects.split(","):
        r = measure(seeds, EFFECTS[name], 60 * args.t_learn_min)
        print(f"| {name} | {r['mean']:.3f} | {r['sd']:.3f} | {r['dance_ticks']:,} | {r['crashes']:,} | {r['nulls']} |",
              flush=True)


if __name__ == "__main__":
    main()
