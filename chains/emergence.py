"""Behaviour emergence (thesis §6.1): two naive learners, no expert.

A pair has discovered dancing when either agent's rate of R or of L over its
responses of the last 2 minutes exceeds a threshold (90%; 80% for the reward
conditions of Fig. 6.3), checked after every episode.
"""
from __future__ import annotations

from dataclasses import dataclass

from .chain import tail_rates
from .pair import PairConfig


@dataclass
class Discovery:
    seed: int
    discovered_s: float | None
    direction: str | None


def discovery(run, episode_ends, threshold: float, window_s: float = 120.0) -> tuple:
    for t_end in episode_ends:
        if t_end < window_s:
            continue
        for log in (run.agent0_responses, run.responses):
            rates = tail_rates([x for x in log if x[0] <= t_end], t_end, window_s)
            for d in ("R", "L"):
                if (rates[d] or 0.0) > threshold:
                    return t_end, d
    return None, None


def run_emergence(seeds, config: PairConfig = PairConfig(t_learn_s=3600.0), brain_params=None,
                  threshold: float = 0.9, progress=None, pool=None, chunks: int = 1,
                  bus: bool = False) -> list[Discovery]:
    from .pair_command import run_condition

    seeds = list(seeds)
    runs, _, _ = run_condition(seeds, ["learner"] * len(seeds), config, brain_params, pool, chunks,
                               progress or (lambda k: None), record=[], bus=bus)
    ends = [t for t, _ in runs[0].episode_success]
    return [Discovery(r.seed, *discovery(r, ends, threshold)) for r in runs]
