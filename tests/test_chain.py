"""Transmission chains: role alternation, lifetimes, metrics on hand-worked examples, command outputs."""
import json

import numpy as np
import pytest

import chains.chain as chain_mod
from chains.chain import Chain, ChainAgent, pathway_weights, run_chains
from chains.chain_command import fail_rate_by_generation
from chains.cli import main
from chains.pair import PairConfig


def agent(g, r, l, n=0.0, success=None):
    return ChainAgent(generation=g, rates={"R": r, "L": l, "N": n}, success=success, weight_ratio=1.0)


def test_emergence_and_breakdowns_by_hand():
    c = Chain(seed=0, initial=None, agents=[agent(1, .5, .5), agent(2, .2, .8), agent(3, .05, .95),
                                            agent(4, .5, .5), agent(5, .95, .05), agent(6, .7, .3),
                                            agent(7, .4, .6)])
    assert c.emerged_generation == 3        # first >= 90% of one direction
    assert c.breakdowns == 2                # L dancing broke at g4 (0.5 < 0.6); R dancing broke at g7 (0.4)


def test_fail_rate_is_cumulative_over_expert_chains():
    a = Chain(0, "R", [agent(1, 1, 0, success=1.0), agent(2, .5, .5, success=0.5), agent(3, 1, 0, success=1.0)])
    b = Chain(1, "L", [agent(1, 0, 1, success=1.0), agent(2, 0, 1, success=1.0), agent(3, .7, .3, success=0.3)])
    c = Chain(2, "R", [agent(g, 1, 0, success=1.0) for g in (1, 2, 3)])
    naive = Chain(3, None, [agent(g, .5, .5) for g in (1, 2, 3)])
    assert fail_rate_by_generation([a, b, c, naive]) == pytest.approx([0.0, 1 / 3, 2 / 3])
    assert fail_rate_by_generation([naive]) == []


def test_pathway_weight_ratio():
    w = np.zeros((5, 5))
    w[0, 1], w[1, 3], w[0, 2], w[2, 4] = 2.0, 5.0, 4.0, 10.0
    assert pathway_weights(w) == (10.0, 40.0)


def test_each_learner_becomes_the_next_teacher_and_newcomers_are_naive(monkeypatch):
    calls = []
    real = chain_mod.run_pairs

    def spy(seeds, kinds, config, params, initial_state=None, **kw):
        runs, agents = real(seeds, kinds, config, params, initial_state=initial_state, **kw)
        calls.append((list(kinds), initial_state.copy(), agents.brain.snapshot(), agents.learner_idx.copy()))
        return runs, agents

    monkeypatch.setattr(chain_mod, "run_pairs", spy)
    out = run_chains([5, 6], ["R", None], 3, PairConfig(t_learn_s=30.0))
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
    args = ["run", "chain", "--runs", "2", "--generations", "2", "--t-learn", "1m", "--no-progress"]
    assert main(args + ["--out", str(tmp_path / "a")]) == 0
    assert main(args + ["--workers", "2", "--out", str(tmp_path / "b")]) == 0
    a = json.loads((tmp_path / "a" / "summary.json").read_text())
    b = json.loads((tmp_path / "b" / "summary.json").read_text())
    assert a["chains"] == b["chains"]
    c = a["chains"][0]
    assert set(c) == {"seed", "initial", "emerged_generation", "breakdowns", "agents"}
    assert set(c["agents"][0]) == {"generation", "rates", "success", "weight_ratio"}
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
