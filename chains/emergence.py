"""Behaviour emergence (thesis §6.1): two naive learners, no expert.

Discovery (Fig. 6.2, docs/metrics.md "Emergence"): a pair is "dancing" when the pair's mean "Right"
or "Left" response rate over the last 2 minutes exceeds a threshold (90%; 80% for the reward
conditions of Fig. 6.3), checked after every episode. Rates are the thesis's (§4.2.1; Chapter 6
only renames "success rates" to "response rates"): after each episode, an agent's rate of a
response is its share of the agent's last 10 responses; the rate "in the last 2 minutes" is the
mean of those values over the episodes that end in the last 2 minutes; and the pair's rate is the
mean of its two agents' rates ("the mean response rates of the paired agents", §6.1.3).

Until issue 4 the rule was per agent: either agent's share of R or L among its own responses of the
last 2 minutes. One agent on a streak then counted as a dancing pair while the pair was still
crashing, which made discovery look about twice as fast (docs/reproduction.md, "Emergence speed:
investigation"). That rule is kept as ``rule="any-agent-raw"`` for comparison.
"""
from __future__ import annotations

import dataclasses
import math
import statistics
from bisect import bisect_right
from dataclasses import dataclass
from pathlib import Path

from . import results
from .chain import tail_rates
from .pair import PairConfig, success_series

ROLLING = 10          # §4.2.1: an agent's rate after an episode is over its last 10 responses
WINDOW_S = 120.0      # §6.1.3: "mean response rates ... in the last 2 minutes"
RULES = ("pair", "any-agent", "any-agent-raw")
# What an agent's rate after an episode is computed over: §4.2.1's "rolling mean rate of the last 10 responses"
# (Chapter 6 "switch[es] our terminology from 'agent success rates' to 'agent response rates'"), or §6.1.2's
# "mean response rates are calculated over a rolling window of 20 episodes of interaction" (Fig. 6.1), the one
# definition of Chapter 6's "mean response rates" (docs/metrics.md, "Emergence")
RATES = {"10 responses": (10, "responses"), "20 episodes": (20, "episodes")}
DEFAULT_RATES = "10 responses"


def rate_window(rates: str) -> tuple[int, str]:
    """(size, unit) of a RATES name; ValueError naming the choices for anything else."""
    if rates not in RATES:
        raise ValueError(f"rates must be one of {', '.join(repr(r) for r in RATES)}, got {rates!r}")
    return RATES[rates]


@dataclass
class Discovery:
    seed: int
    discovered_s: float | None
    direction: str | None


def rolling_rates(responses, episode_ends, window: int = ROLLING, unit: str = "responses") -> list[dict]:
    """After each episode end, the rate of R, L and N over the agent's last ``window`` responses (§4.2.1), or
    over its responses of the last ``window`` episodes (unit "episodes", §6.1.2).

    ``responses``: (t, episode, letter) in time order. Before the first response all rates are 0.
    """
    ends = list(episode_ends)
    if unit == "responses":
        series = {d: success_series(responses, d, ends, window) for d in ("R", "L", "N")}
        return [{d: series[d][i][1] or 0.0 for d in series} for i in range(len(ends))]
    times, out = [t for t, _, _ in responses], []
    for i, t_end in enumerate(ends):
        since = bisect_right(times, ends[i - window]) if i >= window else 0
        past = [x for _, _, x in responses[since:bisect_right(times, t_end)]]
        out.append({d: sum(x == d for x in past) / len(past) if past else 0.0 for d in ("R", "L", "N")})
    return out


def agent_rates(run, episode_ends, window_s: float = WINDOW_S, rolling: int = ROLLING,
                unit: str = "responses") -> list[list[dict]]:
    """Per agent (agent0, agent1), after each episode: its rolling rates (``rolling_rates``) averaged
    over the episode ends in (t_end - window_s, t_end]."""
    ends = list(episode_ends)
    out = []
    for log in (run.agent0_responses, run.responses):
        rolled, rates, lo = rolling_rates(log, ends, rolling, unit), [], 0
        for i, t_end in enumerate(ends):
            while ends[lo] <= t_end - window_s + 1e-9:
                lo += 1
            rates.append({d: sum(rolled[j][d] for j in range(lo, i + 1)) / (i + 1 - lo) for d in ("R", "L", "N")})
        out.append(rates)
    return out


def pair_rates(run, episode_ends, window_s: float = WINDOW_S, rates: str = DEFAULT_RATES) -> list[tuple]:
    """(t_end, {R, L, N}) after each episode: the pair's mean response rates over the last ``window_s``,
    the mean of its two agents' ``agent_rates`` (each over the RATES window ``rates``)."""
    ends = list(episode_ends)
    a, b = agent_rates(run, ends, window_s, *rate_window(rates))
    return [(t, {d: (x[d] + y[d]) / 2 for d in ("R", "L", "N")}) for t, x, y in zip(ends, a, b)]


def discovery(run, episode_ends, threshold: float, window_s: float = WINDOW_S, rule: str = "pair",
              rates: str = DEFAULT_RATES) -> tuple:
    """(time, direction) of the first episode end, at least ``window_s`` in, at which the pair is dancing.

    ``rule="pair"``: the pair's mean R or L rate (``pair_rates``) exceeds ``threshold``.
    ``rule="any-agent"``: either agent's own R or L rate (``agent_rates``) exceeds it (a reading of
    Fig. 6.3's "maximum response rate" kept for comparison; docs/reproduction.md).
    ``rule="any-agent-raw"``: the pre-issue-4 rule, either agent's share of R or L among its own
    responses in the last ``window_s`` exceeds ``threshold``. (None, None) if never.
    """
    if rule in ("pair", "any-agent"):
        ends = list(episode_ends)
        series = ([[r for _, r in pair_rates(run, ends, window_s, rates)]] if rule == "pair"
                  else agent_rates(run, ends, window_s, *rate_window(rates)))
        for i, t_end in enumerate(ends):
            if t_end < window_s - 1e-9:
                continue
            for rates in series:
                for d in ("R", "L"):
                    if rates[i][d] > threshold + 1e-9:      # strictly above ("higher than 90%"), float-safe
                        return t_end, d
        return None, None
    if rule != "any-agent-raw":
        raise ValueError(f"rule must be one of {RULES}")
    for t_end in episode_ends:
        if t_end < window_s:
            continue
        for log in (run.agent0_responses, run.responses):
            rates = tail_rates([x for x in log if x[0] <= t_end], t_end, window_s)
            for d in ("R", "L"):
                if (rates[d] or 0.0) > threshold:
                    return t_end, d
    return None, None


def median_discovery_time(times, n_pairs: int):
    """Median discovery time over all ``n_pairs`` pairs (``times``: those that discovered), a pair
    that never discovered counting as later than any; None when half of them or more never did."""
    median = statistics.median(list(times) + [math.inf] * (n_pairs - len(times))) if n_pairs else math.inf
    return None if math.isinf(median) else median


def run_emergence(seeds, config: PairConfig = PairConfig(t_learn_s=3600.0), brain_params=None,
                  threshold: float = 0.9, progress=None, pool=None, chunks: int = 1,
                  bus: bool = False, rule: str = "pair", keep_runs: list | None = None,
                  rates: str = DEFAULT_RATES) -> list[Discovery]:
    """Discovery of every pair (``rates``: the RATES window of an agent's rates); ``keep_runs`` (a list)
    receives the PairRuns, e.g. for rate timelines."""
    from .batches import run_condition

    rate_window(rates)
    seeds = list(seeds)
    runs, _, _ = run_condition(seeds, ["learner"] * len(seeds), config, brain_params, pool, chunks,
                               progress or (lambda k: None), record=[], bus=bus)
    ends = [t for t, _ in runs[0].episode_success]
    if keep_runs is not None:
        keep_runs.extend(runs)
    return [Discovery(r.seed, *discovery(r, ends, threshold, rule=rule, rates=rates)) for r in runs]


def summarise(found: list[Discovery], header: dict) -> dict:
    """The summary.json of an emergence run: when and in which direction its pairs discovered dancing."""
    times = sorted(d.discovered_s for d in found if d.discovered_s is not None)
    return {
        **header,
        "discovered": len(times),
        "first_s": times[0] if times else None,
        "median_s": median_discovery_time(times, len(found)),
        "last_s": times[-1] if len(times) == len(found) else None,
        "directions": {d: sum(x.direction == d for x in found) for d in ("R", "L")},
        "pairs": [dataclasses.asdict(d) for d in found],
        "files": ["emergence.png", "pairs.csv", "rates.csv"],
    }


def config_of(options, config: PairConfig, params) -> dict:
    """The resolved configuration an emergence summary records."""
    return {"pair": {k: v for k, v in dataclasses.asdict(config).items() if k not in ("task", "action")},
            "task": dataclasses.asdict(config.task), "brain": params.to_dict(), "runs": options.runs,
            "threshold": options.threshold, "rates": options.rates,
            "discovery": f"pair's mean R or L rate over the last 2 min > threshold, each agent's rate over its last "
                         f"{options.rates} (docs/metrics.md)"}


def write_files(out: Path, summary: dict, found: list[Discovery], runs, t_learn_s: float) -> None:
    """pairs.csv, rates.csv, emergence.png, and summary.json last."""
    results.write_csv(out / "pairs.csv", ["seed", "discovered_s", "direction"],
                      ([d.seed, d.discovered_s, d.direction] for d in found))
    ends = [t for t, _ in runs[0].episode_success] if runs else []
    rates = summary["config"]["rates"]
    results.write_csv(out / "rates.csv", ["seed", "t_s", "pair_R", "pair_L", "pair_N"],
                      ([r.seed, t, round(x["R"], 4), round(x["L"], 4), round(x["N"], 4)]
                       for r in runs for t, x in pair_rates(r, ends, rates=rates)))
    from .emergence_figures import emergence_figure

    times = sorted(d.discovered_s for d in found if d.discovered_s is not None)
    emergence_figure(times, len(found), summary["directions"], t_learn_s, out / "emergence.png")
    results.write_json(out / "summary.json", summary)
