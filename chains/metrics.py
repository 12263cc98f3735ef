"""Chain statistics of thesis Chapters 5-7 (definitions in docs/metrics.md)."""
from __future__ import annotations

import math

import numpy as np

CORNER = 0.9          # a rate >= 0.9 (or <= 0.1) sits in a corner of an inheritance plot
MATCH = 0.1           # probability matching: |learner - teacher| <= 0.1, away from the corners
STABLE_RUN = 3        # a stable chain: at least 3 consecutive learners dancing the same direction
FAILED_BELOW = 0.6    # a chain has failed by generation g when a learner of 1..g had success < 0.6 (Fig. 5.4)


def response_rates(responses, t_from: float, t_to: float) -> dict:
    """Fractions of R, L and N among responses (t, letter) with t_from < t <= t_to (None if there are none)."""
    letters = [r for t, r in responses if t_from < t <= t_to]
    n = len(letters)
    return {x: (letters.count(x) / n if n else None) for x in ("R", "L", "N")}


def half_life(fail_rates) -> int | None:
    """Fig. 5.5: the first generation by which at least half of the chains had failed (None if never)."""
    for g, rate in enumerate(fail_rates, start=1):
        if rate >= 0.5:
            return g
    return None


def fail_rate_by_generation(chains) -> list:
    """Cumulative share of expert-started chains that failed by each generation (None without experts)."""
    started = [c for c in chains if c.initial]
    if not started:
        return []
    n_gen = len(started[0].agents)
    failed_at = [next((a.generation for a in c.agents if a.success is not None and a.success < FAILED_BELOW), None)
                 for c in started]
    return [sum(f is not None and f <= g for f in failed_at) / len(started) for g in range(1, n_gen + 1)]


def inheritance_points(chains, measure) -> list[tuple[float, float]]:
    """(teacher, learner) pairs over consecutive generations; ``measure(agent)`` gives the value (None: skip)."""
    points = []
    for c in chains:
        for a, b in zip(c.agents, c.agents[1:]):
            x, y = measure(a), measure(b)
            if x is not None and y is not None:
                points.append((float(x), float(y)))
    return points


def r2_identity(points, log: bool = False) -> float | None:
    """Thesis footnote 4: 1 - mean squared vertical distance from y = x / mean squared distance from mean(y).

    Not squared, so it can be negative. All points on y = x with no spread in y gives 1; no points gives None.
    ``log``: on log10 of the values (the weight-ratio plots are in log scale).
    """
    if not points:
        return None
    xy = np.log10(np.asarray(points, dtype=float)) if log else np.asarray(points, dtype=float)
    x, y = xy[:, 0], xy[:, 1]
    resid = np.mean((y - x) ** 2)
    spread = np.mean((y - y.mean()) ** 2)
    if spread == 0:
        return 1.0 if resid == 0 else -math.inf
    return float(1.0 - resid / spread)


def _corner(v: float):
    return "L" if v >= CORNER else "R" if v <= 1 - CORNER else None


def categories(points) -> dict:
    """Figs. 6.5-6.6 on (teacher, learner) rates of "L": stable / drops / recoveries / probability matching / other."""
    out = {"stable": 0, "drops": 0, "recoveries": 0, "probability_matching": 0, "other": 0}
    for x, y in points:
        cx, cy = _corner(x), _corner(y)
        if cx is not None and cx == cy:
            out["stable"] += 1
        elif cx is not None:
            out["drops"] += 1            # left a corner (a swap to the other corner counts as a drop)
        elif cy is not None:
            out["recoveries"] += 1       # reached a corner (includes the first emergence)
        elif abs(y - x) <= MATCH:
            out["probability_matching"] += 1
        else:
            out["other"] += 1
    return out


def has_stable_chain(chain, run: int = STABLE_RUN) -> bool:
    streak, direction = 0, None
    for a in chain.agents:
        d = next((k for k in ("R", "L") if (a.rates[k] or 0.0) >= CORNER), None)
        streak = streak + 1 if d is not None and d == direction else (1 if d is not None else 0)
        direction = d
        if streak >= run:
            return True
    return False


def emerged_from_random(chain) -> bool:
    """Dancing arose where the previous learner was not dancing (or, without an expert, at all)."""
    if chain.initial is None and chain.emerged_generation is not None:
        return True
    return any(_corner(b.rates["L"] or 0.0) is not None and _corner(a.rates["L"] or 0.0) is None
               and max(b.rates["R"] or 0.0, b.rates["L"] or 0.0) >= CORNER
               for a, b in zip(chain.agents, chain.agents[1:]))


def society_type(chains) -> str:
    """Table 7.1: A (stable, emergence, breakdowns), B (stable, emergence, none), C (stable, no emergence,
    breakdowns), D (stable, no emergence, none), E (no stable chains)."""
    if not any(has_stable_chain(c) for c in chains):
        return "E"
    emergence = any(emerged_from_random(c) for c in chains)
    breakdowns = any(c.breakdowns > 0 for c in chains)
    return {(True, True): "A", (True, False): "B", (False, True): "C", (False, False): "D"}[(emergence, breakdowns)]
