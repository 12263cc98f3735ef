"""Populations (chains.population): lifetimes and staggering, spawn policies, natural decoupling,
experts replaced by learners, determinism, the command and its files."""
import csv
import dataclasses
import json
import math

import numpy as np
import pytest

from chains.cli import main
from chains.population import (EDGE_BAND_M, SPAWN_CLEARANCE_M, WALL_MARGIN_M, PopulationConfig, _Run,
                               run_population)
from chains.population_metrics import consensus_time, domains
from chains.population_rigs import in_process_rig


def small(**changes) -> PopulationConfig:
    base = dict(n_agents=4, duration_s=60.0, lifetime_s=40.0, sample_s=5.0)
    return PopulationConfig(**{**base, **changes})


def test_ages_are_staggered_and_each_agent_lives_one_lifetime():
    pop = run_population(small(), seed=3)
    died = sorted((a.died_s, a.slot) for a in pop.agents if a.died_s is not None)
    # slot i starts i/4 of a lifetime old: slot 3 dies first, after 10 s, then one every 10 s
    assert died == [(10.0, 3), (20.0, 2), (30.0, 1), (40.0, 0), (50.0, 3)]
    newcomers = [a for a in pop.agents if a.agent >= 4]
    assert [(a.slot, a.born_s) for a in newcomers] == [(3, 10.0), (2, 20.0), (1, 30.0), (0, 40.0), (3, 50.0)]
    for a in newcomers:
        assert a.kind == "learner" and all(t > a.born_s for t, _ in a.responses)
        if a.died_s is not None:
            assert a.died_s - a.born_s == pytest.approx(40.0)
    # every response belongs to the agent living on its slot then
    for a in pop.agents:
        assert all(a.born_s < t <= (a.died_s or math.inf) for t, _ in a.responses)


def test_the_same_seed_gives_the_same_population_and_another_seed_another():
    a, b, c = (run_population(small(duration_s=45.0), seed=s) for s in (5, 5, 6))
    assert a.snapshots == b.snapshots and a.interactions == b.interactions and a.samples == b.samples
    assert [x.responses for x in a.agents] == [x.responses for x in b.agents]
    assert a.final_state.equals(b.final_state)
    assert a.snapshots != c.snapshots


@pytest.mark.parametrize("spawn", ["random", "edge", "replace"])
def test_newcomers_are_placed_by_the_spawn_policy(spawn):
    config = small(spawn=spawn, n_agents=6, arena_size=(2.5, 2.5), lifetime_s=30.0)
    from chains.pair import PAIR_BRAIN
    run = _Run(config, 7, PAIR_BRAIN, in_process_rig(config, 7))
    k = 0
    while not any(a.died_s for a in run.records):
        before = run.rig.world.poses().copy()
        run.tick(k)
        k += 1
    slot = next(a.slot for a in run.records if a.died_s)
    after = run.rig.world.poses()
    others = [j for j in range(6) if j != slot]
    x, y = after[slot, :2]
    if spawn == "replace":                       # the brain is overwritten in place: the robot did not jump
        assert math.hypot(*(after[slot, :2] - before[slot, :2])) < 0.02
    else:
        assert min(math.hypot(x - after[j, 0], y - after[j, 1]) for j in others) >= SPAWN_CLEARANCE_M - 0.02
        assert WALL_MARGIN_M - 0.02 <= x <= 2.5 - WALL_MARGIN_M + 0.02 and WALL_MARGIN_M - 0.02 <= y <= 2.5 - WALL_MARGIN_M + 0.02
        to_wall = min(x, y, 2.5 - x, 2.5 - y)
        if spawn == "edge":
            assert to_wall <= EDGE_BAND_M + 0.02
    assert run.rig.agents.brain.state.ticks[list(run.rig.agents.learner_idx).index(slot)] == 0   # a fresh brain


def _dancing_experts(dance_max_s):
    """Two R experts placed facing each other: they meet at once and dance."""
    from chains.pair import PAIR_BRAIN, PAIR_TASK
    every_tick = dataclasses.replace(PAIR_TASK, repeat_dance_s=0.1, da_latch=False)   # dance_ticks: the dance's length
    config = PopulationConfig(n_agents=2, arena_size=(2.0, 2.0), lifetime_s=3600.0, duration_s=90.0,
                              experts=(("R", 2),), dance_max_s=dance_max_s, sample_s=5.0, task=every_tick)
    run = _Run(config, 1, PAIR_BRAIN, in_process_rig(config, 1))
    run.rig.world.place(0, (0.875, 1.0, 0.0))
    run.rig.world.place(1, (1.125, 1.0, math.pi))
    distance = []
    for k in range(900):
        run.tick(k)
        p = run.rig.world.poses()
        distance.append(math.hypot(*(p[0, :2] - p[1, :2])))
    return run, np.array(distance)


def test_a_dance_ends_on_its_own_after_dance_max_and_the_agents_walk_apart():
    held, d_held = _dancing_experts(dance_max_s=1000.0)
    free, d_free = _dancing_experts(dance_max_s=15.0)
    # without decoupling the experts orbit each other for the whole 90 s
    assert d_held[100:].max() < 0.25
    assert [k for *_, k in held.interactions] == ["dance"]
    # with it they part after about 15 s of dancing (then, the arena being small, they may meet again)
    first_apart = int(np.argmax(d_free > 0.3))
    assert 150 <= first_apart <= 300, first_apart
    assert free.records[0].dance_ticks < held.records[0].dance_ticks


def test_experts_die_like_the_others_and_learners_replace_them():
    pop = run_population(small(experts=(("R", 1), ("L", 1)), duration_s=45.0), seed=2)
    assert [a.kind for a in pop.agents[:4]] == ["R", "L", "learner", "learner"]
    assert (pop.agents[1].died_s, pop.agents[0].died_s) == (30.0, 40.0)          # the L expert, then the R one
    successors = {a.slot: a for a in pop.agents[4:]}
    assert successors[1].kind == successors[0].kind == "learner"
    assert pop.final_state.n_agents == 4                                           # every robot has a brain now


def test_domains_and_consensus():
    xy = [(0, 0), (0.3, 0), (0.6, 0), (3, 3), (3.3, 3), (5, 5)]
    prefs = ["R", "R", "R", "L", "L", None]
    found = domains(xy, prefs, adults=range(6), radius_m=0.5)
    assert found["domains_R"] == 1 and found["domains_L"] == 1 and found["largest_domain"] == 3
    assert found["border_share"] == 0.0
    mixed = domains([(0, 0), (0.3, 0)], ["R", "L"], adults=[0, 1], radius_m=0.5)
    assert mixed["domains_R"] == 1 and mixed["domains_L"] == 1 and mixed["border_share"] == 1.0
    samples = [{"t_s": 1.0, "adults": 5, "share_R": 0.8, "share_L": 0.2},
               {"t_s": 2.0, "adults": 1, "share_R": 1.0, "share_L": 0.0},
               {"t_s": 3.0, "adults": 5, "share_R": 0.2, "share_L": 0.9}]
    assert consensus_time(samples) == (3.0, "L")


def test_bad_population_flags_are_one_line_errors(capsys, tmp_path):
    for argv, needle in ((["--agents", "1"], "at least 2"), (["--spawn", "nowhere"], "invalid choice"),
                         (["--experts", "R:x"], "R:k,L:k"), (["--agents", "40", "--arena-size", "1"], "too small"),
                         (["--experts", "R:3,L:1", "--agents", "3"], "do not fit"), (["--lifetime", "0.05s"], "")):
        with pytest.raises(SystemExit) as exit_:
            main(["run", "population", "--out", str(tmp_path / "never"), "--no-progress", *argv])
        message = f"{exit_.value.code} {capsys.readouterr().err}"
        assert needle in message and "Traceback" not in message, (argv, message)
        assert not (tmp_path / "never").exists()


def test_the_command_writes_its_folder(tmp_path):
    out = tmp_path / "pop"
    assert main(["run", "population", "--agents", "4", "--hours", "0.02", "--lifetime", "40s", "--sample", "10s",
                 "--seed", "4", "--out", str(out), "--no-progress"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["experiment"] == "population" and summary["aggregate"]["agents_died"] == 7
    for name in ("agents.csv", "samples.csv", "snapshots.csv", "interactions.csv", "shares.png", "map.png",
                 "population.gif", "final_states.npz"):
        assert (out / name).stat().st_size > 0, name
    rows = list(csv.DictReader((out / "agents.csv").open()))
    assert len(rows) == summary["aggregate"]["agents_lived"] == 11


def _same(a, b) -> bool:
    return ([vars(x) for x in a.agents] == [vars(x) for x in b.agents] and a.samples == b.samples
            and a.snapshots == b.snapshots and a.interactions == b.interactions and a.final_state.equals(b.final_state))


def test_the_same_seed_gives_the_same_population_alone_batched_or_over_workers():
    from chains.population import run_populations
    config = PopulationConfig(n_agents=4, arena_size=(0.75, 0.75), lifetime_s=40.0, duration_s=90.0, spawn="random",
                              experts=(("R", 2), ("L", 1)), sample_s=5.0)
    seeds = [0, 1, 2]
    alone = [run_population(config, s) for s in seeds]
    assert sum(len(p.interactions) for p in alone) > 0
    batched = run_populations(config, seeds, batch=3)                 # three arenas of one world
    pooled = run_populations(config, seeds, batch=2, workers=2)       # a batch of two and one alone, in two processes
    assert all(_same(a, b) for a, b in zip(alone, batched))
    assert all(_same(a, b) for a, b in zip(alone, pooled))
