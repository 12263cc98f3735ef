"""Transmission chains: role alternation, lifetimes, metrics on hand-worked examples, command outputs."""
import json

import numpy as np
import pytest

import chains.chain as chain_mod
from chains.chain import (Chain, ChainAgent, episode_ends, final_rates, pathway_weights, run_chains,
                          tail_rates)
from chains.metrics import fail_rate_by_generation
from chains.cli import main
from chains.pair import PairConfig, run_pairs
from chains.rig import Layout

# 14 responses: L L, then 9 R and an N by t = 12 s, then L L at 50 and 55 s
LOG = [(float(t), 0, x) for t, x in zip(range(1, 13), "LLRRRRRRRRRN")] + [(50.0, 3, "L"), (55.0, 3, "L")]


def agent(g, r, l, n=0.0, success=None):
    return ChainAgent(generation=g, rates={"R": r, "L": l, "N": n}, success=success, weight_ratio=1.0)


def test_emergence_and_breakdowns_by_hand():
    c = Chain(seed=0, initial=None, agents=[agent(1, .5, .5), agent(2, .2, .8), agent(3, .05, .95),
                                            agent(4, .5, .5), agent(5, .95, .05), agent(6, .7, .3),
                                            agent(7, .4, .6)])
    assert c.emerged_generation == 3        # first >= 90% of one direction
    assert c.breakdowns == 2                # L dancing broke at g4 (0.5 < 0.6); R dancing broke at g7 (0.4)
    assert c.dancing_history() == [(3, "L"), (4, None), (5, "R"), (7, None)]
    assert c.swaps == 1                     # danced L, broke down, then R


def test_a_breakdown_and_a_new_start_in_one_generation_and_no_swap_when_the_direction_returns():
    c = Chain(seed=0, initial=None, agents=[agent(1, .95, .05), agent(2, .05, .95), agent(3, .5, .5),
                                            agent(4, .02, .98), agent(5, .97, .03)])
    assert c.dancing_history() == [(1, "R"), (2, None), (2, "L"), (3, None), (4, "L"), (5, None), (5, "R")]
    assert c.breakdowns == 3 and c.swaps == 2           # R -> L, (L again: no swap), L -> R
    d = Chain(seed=1, initial=None, agents=[agent(1, .95, .05), agent(2, .5, .5), agent(3, .92, .08)])
    assert d.breakdowns == 1 and d.swaps == 0


def test_fail_rate_is_cumulative_over_expert_chains():
    a = Chain(0, "R", [agent(1, 1, 0, success=1.0), agent(2, .5, .5, success=0.5), agent(3, 1, 0, success=1.0)])
    b = Chain(1, "L", [agent(1, 0, 1, success=1.0), agent(2, 0, 1, success=1.0), agent(3, .7, .3, success=0.3)])
    c = Chain(2, "R", [agent(g, 1, 0, success=1.0) for g in (1, 2, 3)])
    naive = Chain(3, None, [agent(g, .5, .5) for g in (1, 2, 3)])
    assert fail_rate_by_generation([a, b, c, naive]) == pytest.approx([0.0, 1 / 3, 2 / 3])
    assert fail_rate_by_generation([naive]) == []


def test_final_rates_by_hand():
    # window (30, 60]: the episode ends 45 and 60. After 45 s the last 10 responses are the 3rd..12th:
    # 9 R, 1 N. After 60 s they are the 5th..14th: 7 R, 1 N, 2 L. Mean of the two episodes:
    rates = final_rates(LOG, [15, 30, 45, 60], t_end=60, window=30)
    assert rates == pytest.approx({"R": (0.9 + 0.7) / 2, "L": (0.0 + 0.2) / 2, "N": 0.1})
    # the raw share of the responses in (30, 60] sees only the two L's
    assert tail_rates(LOG, 60, 30) == {"R": 0.0, "L": 1.0, "N": 0.0}
    # a smaller rolling window: after 45 s the last 4 are R R R N; after 60 s R N L L
    assert final_rates(LOG, [45, 60], 60, 30, rolling=4) == pytest.approx({"R": 0.5, "L": 0.25, "N": 0.25})
    # the window is (t_end - window, t_end]: 30 s is out, 45 s in
    assert final_rates(LOG, [30], 60, 30) == {"R": None, "L": None, "N": None}


def test_final_rates_skip_episodes_before_the_first_response():
    # one response, R at 50 s: the episode ending at 45 s has no responses yet and is skipped
    assert final_rates([(50.0, 3, "R")], [45, 60], 60, 30) == {"R": 1.0, "L": 0.0, "N": 0.0}
    assert final_rates([], [45, 60], 60, 30) == {"R": None, "L": None, "N": None}


def test_episode_ends_are_those_the_pair_runs_log():
    assert episode_ends(PairConfig(t_learn_s=60.0)) == [15.0, 30.0, 45.0, 60.0]
    assert episode_ends(PairConfig(t_learn_s=40.0)) == [15.0, 30.0, 40.0]     # a short last episode
    config = PairConfig(t_learn_s=12 * 60.0)
    assert len([e for e in episode_ends(config) if e > config.t_learn_s - config.final_window_s]) == 8


def test_final_rates_are_the_pairs_final_success_and_the_emergence_rates():
    from chains.emergence import rolling_rates
    config = PairConfig(t_learn_s=180.0)
    runs, _ = run_pairs([3, 4], ["R", "L"], config)
    for run in runs:
        ends = [t for t, _ in run.episode_success]
        assert ends == episode_ends(config)
        rates = final_rates(run.responses, ends, config.t_learn_s, config.final_window_s)
        assert rates[run.expert] == pytest.approx(run.final_success)            # §4.2.1, as in run pair
        assert sum(rates.values()) == pytest.approx(1.0)
        tail = [e for e in ends if e > config.t_learn_s - config.final_window_s]
        rolled = rolling_rates(run.responses, tail)                              # as in run emergence
        assert run.responses[0][0] <= tail[0]
        assert rates == pytest.approx({d: np.mean([r[d] for r in rolled]) for d in "RLN"})


def test_chain_agents_get_the_final_rates_of_their_learning_role(monkeypatch):
    seen = []
    real = chain_mod.run_pairs

    def spy(*a, **kw):
        runs, finals = real(*a, **kw)
        seen.append(runs)
        return runs, finals

    monkeypatch.setattr(chain_mod, "run_pairs", spy)
    config = PairConfig(t_learn_s=150.0)
    out = run_chains([5, 6], ["R", None], 3, config)
    for g, runs in enumerate(seen, start=1):
        for c, run in zip(out, runs):
            a = c.agents[g - 1]
            assert a.rates == final_rates(run.responses, episode_ends(config), 150.0, 120.0)
            assert a.success == (a.rates["R"] if c.initial else None)
    assert out[0].agents[0].success == pytest.approx(seen[0][0].final_success)   # generation 1 = an isolated pair


def test_pathway_weight_ratio():
    w = np.zeros((5, 5))
    w[0, 1], w[1, 3], w[0, 2], w[2, 4] = 2.0, 5.0, 4.0, 10.0
    assert pathway_weights(w) == (10.0, 40.0)


def test_each_learner_becomes_the_next_teacher_and_newcomers_are_naive(monkeypatch):
    calls = []
    real = chain_mod.run_pairs

    def spy(seeds, kinds, config, params, initial_state=None, **kw):
        runs, finals = real(seeds, kinds, config, params, initial_state=initial_state, **kw)
        calls.append((list(kinds), initial_state.copy(), finals.state, np.array(Layout.of(seeds, kinds).brain_robots)))
        return runs, finals

    monkeypatch.setattr(chain_mod, "run_pairs", spy)
    out = run_chains([5, 6], ["R", None], 4, PairConfig(t_learn_s=30.0))   # A0 + 3 learners
    assert [k for k, *_ in calls] == [["R", "learner"], ["learner", "learner"], ["learner", "learner"]]
    for g in range(1, 3):
        prev_final, prev_rows = calls[g - 1][2], calls[g - 1][3]
        _, start, _, rows = calls[g]
        for k in range(2):
            learner_prev = int(np.flatnonzero(prev_rows == 2 * k + 1)[0])
            teacher_now = int(np.flatnonzero(rows == 2 * k)[0])
            newcomer = int(np.flatnonzero(rows == 2 * k + 1)[0])
            assert start.select(teacher_now).equals(prev_final.select(learner_prev))   # learner -> teacher
            assert start.ticks[newcomer] == 0 and np.array_equal(start.w[newcomer], start.w_init[newcomer])
    ticks_per_generation = 300
    final = calls[-1][2]
    # a middle agent has lived two generations (learner, then teacher) when it leaves
    assert final.ticks[int(np.flatnonzero(calls[-1][3] == 0)[0])] == 2 * ticks_per_generation
    assert [a.generation for a in out[0].agents] == [1, 2, 3]
    assert out[0].agents[0].success is not None and out[1].agents[0].success is None


def test_chain_cli_outputs_and_workers_agree(tmp_path):
    args = ["run", "chain", "--runs", "2", "--generations", "3", "--t-learn", "1m", "--no-progress"]
    assert main(args + ["--out", str(tmp_path / "a")]) == 0
    assert main(args + ["--workers", "2", "--out", str(tmp_path / "b")]) == 0
    a = json.loads((tmp_path / "a" / "summary.json").read_text())
    b = json.loads((tmp_path / "b" / "summary.json").read_text())
    assert a["chains"] == b["chains"]
    c = a["chains"][0]
    assert set(c) == {"seed", "initial", "emerged_generation", "breakdowns", "swaps", "agents"}
    assert set(c["agents"][0]) == {"generation", "rates", "success", "weight_ratio", "n_responses"}
    assert (tmp_path / "a" / "chains.png").stat().st_size > 5000
    assert len((tmp_path / "a" / "agents.csv").read_text().splitlines()) == 1 + 2 * 2
    from controller import state_io
    state, *_ = state_io.load(tmp_path / "a" / "states" / "chain0.npz")
    assert state.n_agents == 2


def test_discovery_rule_by_hand():
    from chains.emergence import discovery
    from chains.pair import PairRun
    run = PairRun(seed=0, expert="learner")
    run.agent0_responses = [(t, 0, "R" if t < 100 else "L") for t in range(10, 400, 10)]
    run.responses = [(t, 0, "R" if t % 20 else "L") for t in range(10, 400, 10)]   # 50/50: never
    ends = list(range(15, 400, 15))
    t, d = discovery(run, ends, 0.9, rule="any-agent-raw")   # the pre-issue-4 per-agent rule
    # window (t - 120, t]: at t = 195 it holds R at 80, 90 and L at 100..190 (10/12 = 0.83);
    # at t = 210 it holds only L (100..210): discovered, L
    assert d == "L" and t == 210


def test_emergence_cli(tmp_path):
    out = tmp_path / "em"
    assert main(["run", "emergence", "--runs", "2", "--t-learn", "3m", "--out", str(out), "--no-progress"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert [p["seed"] for p in s["pairs"]] == [0, 1]
    assert all(set(p) == {"seed", "discovered_s", "direction"} for p in s["pairs"])
    assert (out / "emergence.png").stat().st_size > 3000
