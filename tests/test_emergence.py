"""Discovery rule of the emergence experiment (thesis §6.1.3, Fig. 6.2; docs/metrics.md "Emergence")."""
import json

import pytest

from chains.cli import main
from chains.emergence import discovery, pair_rates, rolling_rates
from chains.pair import PairRun

ENDS = [15.0 * k for k in range(1, 41)]          # 40 episodes of 15 s


def one_per_episode(letters):
    """One response per episode, 5 s before its end."""
    return [(ENDS[k] - 5.0, k, x) for k, x in enumerate(letters)]


def alternating_then(letter, n_alt=10, n=40):
    return ["LR"[i % 2] if i < n_alt else letter for i in range(n)]


def test_rolling_rates_are_over_the_last_10_responses():
    log = one_per_episode(alternating_then("R"))
    rates = rolling_rates(log, ENDS)
    assert rates[0] == {"R": 0.0, "L": 1.0, "N": 0.0}           # one response so far: L
    assert rates[9]["R"] == pytest.approx(0.5)                  # L R L R ... R
    assert [round(r["R"], 2) for r in rates[10:19]] == [0.6, 0.6, 0.7, 0.7, 0.8, 0.8, 0.9, 0.9, 1.0]
    assert rolling_rates([], ENDS[:2]) == [{"R": 0.0, "L": 0.0, "N": 0.0}] * 2


def test_rates_over_20_episodes_count_every_response_of_the_last_20_episodes():
    # §6.1.2's window: two responses in each of the first 10 episodes (L, then R), then one R per episode
    log = [(ENDS[k] - 6.0, k, "L") for k in range(10)] + [(ENDS[k] - 3.0, k, "R") for k in range(10)]
    log = sorted(log + [(ENDS[k] - 5.0, k, "R") for k in range(10, 40)])
    rates = rolling_rates(log, ENDS, 20, "episodes")
    assert rates[9] == {"R": 0.5, "L": 0.5, "N": 0.0}                    # 20 responses in episodes 0..9
    assert rates[19]["R"] == pytest.approx(20 / 30)                       # episodes 0..19: 10 L among 30
    assert rates[29]["R"] == pytest.approx(1.0)                           # episodes 10..29: R only
    assert rolling_rates(log, ENDS, 10)[19]["R"] == 1.0                   # the last 10 responses, for contrast
    assert rolling_rates([], ENDS[:2], 20, "episodes") == [{"R": 0.0, "L": 0.0, "N": 0.0}] * 2


def test_a_20_episode_window_finds_discovery_later_than_10_responses():
    run = PairRun(seed=0, expert=None)
    run.agent0_responses = one_per_episode(alternating_then("R", n_alt=8))
    run.responses = one_per_episode(alternating_then("R", n_alt=8))
    t10, d10 = discovery(run, ENDS, 0.9)
    t20, d20 = discovery(run, ENDS, 0.9, rates="20 episodes")
    assert d10 == d20 == "R" and t20 > t10
    with pytest.raises(ValueError, match="rates must be one of"):
        discovery(run, ENDS, 0.9, rates="7 days")


def test_pair_rate_is_the_mean_of_both_agents_over_the_last_2_minutes():
    run = PairRun(seed=0, expert="learner")
    run.agent0_responses = one_per_episode(["L"] * 40)
    run.responses = one_per_episode(["R"] * 40)
    rates = pair_rates(run, ENDS)
    assert all(x["L"] == pytest.approx(0.5) and x["R"] == pytest.approx(0.5) for _, x in rates)
    run.responses = one_per_episode(alternating_then("R"))
    t, x = pair_rates(run, ENDS)[21]                            # episodes 15..22 in (210, 330]
    assert t == 330.0
    assert x["R"] == pytest.approx((0.8 + 0.8 + 0.9 + 0.9 + 1 + 1 + 1 + 1) / 8 / 2)


def test_one_agent_on_a_streak_is_not_a_dancing_pair():
    # agent0 always L, agent1 alternates: the pair crashes half its meetings and never dances
    run = PairRun(seed=0, expert="learner")
    run.agent0_responses = one_per_episode(["L"] * 40)
    run.responses = one_per_episode(alternating_then("L", n_alt=40))
    assert discovery(run, ENDS, 0.9) == (None, None)
    # the pre-issue-4 per-agent rule counted it as discovered after the first 2 minutes
    assert discovery(run, ENDS, 0.9, rule="any-agent-raw") == (120.0, "L")
    # so does the per-agent reading of the §4.2.1 rates: agent0's L rate is 1.0 from the start
    assert discovery(run, ENDS, 0.9, rule="any-agent") == (120.0, "L")


def test_any_agent_rule_takes_the_agent_that_gets_there_first():
    run = PairRun(seed=0, expert="learner")
    run.agent0_responses = one_per_episode(alternating_then("R", n_alt=20))
    run.responses = one_per_episode(alternating_then("R"))
    # agent1 alone: window 15..22 first above 0.9 (0.925), as in the pair test below; agent0 is later
    assert discovery(run, ENDS, 0.9, rule="any-agent") == (330.0, "R")
    assert discovery(run, ENDS, 0.9)[0] > 330.0                 # the pair's mean waits for agent0


def test_both_agents_dancing_is_discovered_after_the_thesis_window():
    run = PairRun(seed=0, expert="learner")
    run.agent0_responses = one_per_episode(alternating_then("R"))
    run.responses = one_per_episode(alternating_then("R"))
    # mean of the rolling-10 R rate over episodes 14..21 is 0.8875, over 15..22 0.925
    assert discovery(run, ENDS, 0.9) == (330.0, "R")
    assert discovery(run, ENDS, 0.8)[0] == 300.0                # 12..19: exactly 0.8 (not above); 13..20: 0.85
    # the raw share over (t - 120, t]: 8/8 R at 255 s (responses 9..16; the alternation ends on R)
    assert discovery(run, ENDS, 0.9, rule="any-agent-raw") == (255.0, "R")
    with pytest.raises(ValueError):
        discovery(run, ENDS, 0.9, rule="nope")


def test_emergence_cli_writes_pair_rates(tmp_path):
    out = tmp_path / "em"
    assert main(["run", "emergence", "--runs", "2", "--t-learn", "2m", "--out", str(out), "--no-progress"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert "rates.csv" in s["files"] and "pair" in s["config"]["discovery"]
    rows = (out / "rates.csv").read_text().splitlines()
    assert rows[0] == "seed,t_s,pair_R,pair_L,pair_N" and len(rows) == 1 + 2 * 8


def test_emergence_cli_takes_the_20_episode_rates_and_records_them(tmp_path):
    from chains.schemas import validate

    runs = {}
    for rates in ("10 responses", "20 episodes"):
        out = tmp_path / rates.replace(" ", "_")
        assert main(["run", "emergence", "--runs", "2", "--t-learn", "6m", "--rates", rates, "--out", str(out),
                     "--no-progress"]) == 0
        s = json.loads((out / "summary.json").read_text())
        validate(s)
        assert s["config"]["rates"] == rates and rates in s["config"]["discovery"]
        runs[rates] = (out / "rates.csv").read_text().splitlines()
    # the same simulation (the rate window only reads it), measured two ways: after the tenth episode the windows
    # part, since a 10-response window no longer holds every response so far
    assert runs["10 responses"][:2] == runs["20 episodes"][:2] and runs["10 responses"] != runs["20 episodes"]


def test_median_discovery_time_counts_undiscovered_pairs_as_latest():
    from chains.emergence import median_discovery_time as _median_time

    assert _median_time([60.0, 120.0, 180.0], 3) == 120.0
    assert _median_time([60.0, 120.0, 180.0], 4) == 150.0     # the fourth pair never: later than any
    assert _median_time([60.0, 120.0], 3) == 120.0
    assert _median_time([60.0, 120.0], 4) is None             # half never discovered: no median
    assert _median_time([], 0) is None
