"""Populations over the bus and in the emulated lab (chains/population_bus.py)."""
from __future__ import annotations

import json

import pytest

from chains.cli import main
from chains.population import PopulationConfig, run_population
from chains.population_bus import population_rig

LAB = "hw_configs/emulated_population_lab/lab.toml"


def test_a_population_over_the_bus_is_the_in_process_one_bit_for_bit():
    # four agents, two of them experts, in a small arena: dances, crashes, decoupling, deaths, experts replaced by
    # learners and newcomers moved by the spawn policy, all within 90 s
    config = PopulationConfig(n_agents=4, arena_size=(0.75, 0.75), lifetime_s=40.0, duration_s=90.0, spawn="random",
                              experts=(("R", 2), ("L", 1)), sample_s=5.0)
    alone = run_population(config, seed=0)
    with population_rig(True, None, config) as rig:
        bus = run_population(config, seed=0, rig=rig)
    assert sum(a.dance_ticks for a in alone.agents) > 0 and sum(a.crashes for a in alone.agents) > 0
    assert len(alone.agents) > config.n_agents + 3
    assert [vars(a) for a in bus.agents] == [vars(a) for a in alone.agents]
    assert bus.samples == alone.samples and bus.snapshots == alone.snapshots
    assert bus.interactions == alone.interactions
    assert bus.final_state.equals(alone.final_state)


@pytest.mark.realtime
def test_the_emulated_lab_runs_a_population_with_brains_replaced_in_place(tmp_path):
    from chains import experiments

    options = experiments.PopulationOptions(agents=4, seed=0, hours=40 / 3600, lifetime_s=20.0, spawn="replace",
                                            experts=(("R", 1),), sample_s=10.0, render=False, lab=LAB)
    result = experiments.population(options, tmp_path / "pop")
    pop = result.population
    assert pop.config.arena == (2.0, 2.0)                     # the lab's own arena
    died = [a for a in pop.agents if a.died_s is not None]
    assert len(died) >= 6 and len(pop.agents) == 4 + len(died)
    assert pop.agents[0].kind == "R" and pop.agents[0].died_s is not None
    # every robot ends with a learner, each a brain overwritten when its agent was born: its brain has ticked
    # for the agent's own life, not for the robot's 40 s
    assert pop.final_state.n_agents == 4
    living = sorted((a for a in pop.agents if a.died_s is None), key=lambda a: a.slot)
    for row, agent in enumerate(living):
        assert 0 < pop.final_state.ticks[row] <= round((40.0 - agent.born_s) / 0.1) + 2
    assert (tmp_path / "pop" / "summary.json").exists()


@pytest.mark.parametrize("flags, needle", [(["--spawn", "random"], "--spawn replace"),
                                           (["--spawn", "replace", "--bus"], "--bus and --lab exclude each other")])
def test_a_lab_population_must_replace_in_place_and_the_error_is_one_line(capsys, tmp_path, flags, needle):
    with pytest.raises(SystemExit) as exit_:
        main(["run", "population", "--agents", "4", "--lab", LAB, *flags, "--out", str(tmp_path / "p")])
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and needle in err and "Traceback" not in err
    assert not (tmp_path / "p").exists()


def test_a_rig_that_stops_midway_loses_nothing_recorded_and_says_so(tmp_path):
    from chains import results
    from chains.population_rigs import ArenaRig, PopulationArenas
    from chains.population_summary import config_record, write
    from chains.schemas import validate
    from chains.pair import PAIR_BRAIN

    class RobotLost(RuntimeError):
        pass

    class FailingRig(ArenaRig):
        name = "--lab"
        failures = (RobotLost,)

        def step(self):
            if self.k == 250:
                raise RobotLost("emu-1 could not drive on: it needs a hand")
            return super().step()

    config = PopulationConfig(n_agents=4, lifetime_s=20.0, duration_s=60.0, sample_s=5.0)
    pop = run_population(config, seed=1, rig=FailingRig(PopulationArenas(config, [1]), 0))
    whole = run_population(config, seed=1)
    assert pop.stopped.startswith("--lab stopped at t = 25.0 s of 60 s: emu-1 could not drive on")
    assert pop.ran_s == 25.0 and pop.final_state is not None
    assert pop.samples == whole.samples[:5]                       # everything before the stop is the whole run's
    assert [a.responses for a in pop.agents] == [[r for r in a.responses if r[0] <= 25.0] for a in whole.agents[:len(pop.agents)]]
    header = {**results.header("population", None, config_record(config, PAIR_BRAIN, "--lab x")), "seed": 1}
    summary = write(pop, tmp_path, PAIR_BRAIN, header, render=False)
    assert summary["warnings"] and summary["warnings"][0].startswith("incomplete: --lab stopped at t = 25.0 s")
    validate(json.loads((tmp_path / "summary.json").read_text()))


@pytest.mark.realtime
def test_a_bus_node_killed_midway_ends_a_population_with_its_record_written(tmp_path, monkeypatch):
    from chains import experiments
    from chains.population_bus import BusPopulationRig

    step = BusPopulationRig.step

    def step_then_kill(rig):
        if rig.k == 200:                                      # 20 s in: a controller process dies
            rig.stack.processes[next(label for label in rig.stack.processes if label.startswith("controller"))].kill()
        return step(rig)

    monkeypatch.setattr(BusPopulationRig, "step", step_then_kill)
    options = experiments.PopulationOptions(agents=4, seed=0, hours=60 / 3600, lifetime_s=30.0, spawn="replace",
                                            sample_s=5.0, render=False, bus=True)
    with pytest.raises(experiments.IncompleteRun) as stop:
        experiments.population(options, tmp_path / "pop")
    assert "--bus stopped at t = 20.0 s of 60 s" in str(stop.value)
    summary = json.loads((tmp_path / "pop" / "summary.json").read_text())
    assert summary["warnings"][0].startswith("incomplete: --bus stopped at t = 20.0 s")
    samples = (tmp_path / "pop" / "samples.csv").read_text().splitlines()
    assert len(samples) == 1 + 4                              # the header and the samples at 5, 10, 15 and 20 s
