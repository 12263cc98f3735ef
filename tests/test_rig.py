"""The one episode loop (chains.rig.run_episodes) over a rig: batches, logs, and what a failing rig leaves."""
import numpy as np
import pytest

from chains.inprocess_rig import InProcessRig
from chains.pair import PairConfig, run_pairs
from chains.rig import Layout, RunInterrupted, episode_lengths


class OneAtATime(InProcessRig):
    """The in-process rig taking one run per batch, as a lab of two robots does; fails at batch ``fail_at``."""
    name = "one at a time"

    def __init__(self, fail_at=None):
        super().__init__()
        self.fail_at, self.batches = fail_at, 0

    def capacity(self, n_runs):
        return 1

    def start(self, layout, config, params, initial_state, label=""):
        self.batches += 1
        if self.batches == self.fail_at:
            raise RuntimeError("emu-1 needs a hand")
        super().start(layout, config, params, initial_state, label)


def test_batches_of_one_give_the_runs_a_batch_of_all_gives():
    config = PairConfig(t_learn_s=30.0)
    together, finals = run_pairs([3, 4, 5], ["R", "L", "R"], config)
    alone, finals_alone = run_pairs([3, 4, 5], ["R", "L", "R"], config, rig=OneAtATime())
    assert [r.responses for r in together] == [r.responses for r in alone]
    assert [r.outcomes for r in together] == [r.outcomes for r in alone]
    assert finals.state.equals(finals_alone.state)


def test_a_rig_failing_after_complete_batches_keeps_them():
    with pytest.raises(RunInterrupted) as caught:
        run_pairs([3, 4, 5], ["R", "L", "R"], PairConfig(t_learn_s=30.0), rig=OneAtATime(fail_at=3))
    exc = caught.value
    assert exc.completed == 2 and [r.seed for r in exc.runs] == [3, 4]
    assert all(r.final_success is not None for r in exc.runs) and exc.finals.state.n_agents == 2
    assert "needs a hand" in str(exc) and isinstance(exc.__cause__, RuntimeError)
    reference, _ = run_pairs([3, 4], ["R", "L"], PairConfig(t_learn_s=30.0))
    assert [r.responses for r in reference] == [r.responses for r in exc.runs]


def test_a_rig_failing_in_its_first_batch_raises_what_it_raised():
    with pytest.raises(RuntimeError, match="needs a hand") as caught:
        run_pairs([3, 4], ["R", "L"], PairConfig(t_learn_s=30.0), rig=OneAtATime(fail_at=1))
    assert not isinstance(caught.value, RunInterrupted)


def test_layout_and_episodes():
    layout = Layout.of([7, 8], ["R", "learner"])
    assert layout.kinds == ("R", "learner", "learner", "learner") and layout.brain_robots == [1, 2, 3]
    assert layout.agent_seeds == (15, 7, 17, 8)
    assert layout.select([1]).kinds == ("learner", "learner") and layout.brain_rows([2, 3]) == [1, 2]
    assert episode_lengths(PairConfig(t_learn_s=37.3, t_reset_s=10.0)) == [100, 100, 100, 73]
    with pytest.raises(ValueError, match="experts must give"):
        Layout.of([1], ["X"])
    assert np.isclose(sum(episode_lengths(PairConfig())) * 0.1, PairConfig().t_learn_s)


def test_a_rig_stopping_midway_leaves_the_complete_runs_in_the_run_folder(tmp_path, monkeypatch):
    """A lab robot that needs a hand at pair 3 of 4: pairs 1 and 2 are written, marked incomplete, one error line."""
    import json

    import chains.batches
    from chains.cli import main

    def stopping(seeds, experts, config, params, *args, **kwargs):
        return run_pairs(seeds, experts, config, params, rig=OneAtATime(fail_at=3))

    monkeypatch.setattr(chains.batches, "run_condition", stopping)
    out = tmp_path / "pairs"
    with pytest.raises(SystemExit) as stop:
        main(["run", "pair", "--runs", "4", "--t-learn", "30s", "--no-render", "--no-progress", "--out", str(out)])
    message = str(stop.value.code)
    assert message.startswith("error: emu-1 needs a hand") and "2 complete run(s) of 4" in message and str(out) in message
    summary = json.loads((out / "summary.json").read_text())
    assert [r["seed"] for r in summary["runs"]] == [0, 1]
    assert any(w.startswith("incomplete: 2 of 4 runs") for w in summary["warnings"])
    assert (out / "episodes.csv").exists() and (out / "experiment.toml").exists()
    from chains import schemas
    schemas.validate(summary)
