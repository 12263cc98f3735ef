"""The pair experiment's command line and outputs (small sizes; the reproduction itself is statistical)."""
import json

import numpy as np
import pytest

from chains.cli import main
from chains.pair import PairConfig, run_pairs


def test_pair_cli_writes_summary_episodes_figures_and_renderings(tmp_path):
    out = tmp_path / "pair"
    assert main(["run", "pair", "--runs", "2", "--t-learn", "1m", "--seed", "3", "--out", str(out), "--no-progress"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert {"mean_final_success", "std_final_success", "runs", "config", "versions"} <= set(s)
    assert [r["seed"] for r in s["runs"]] == [3, 4] and [r["expert"] for r in s["runs"]] == ["R", "L"]
    for r in s["runs"]:
        assert len(r["responses"]) == 4 and set(r["responses"]) <= {"R", "L", "N", None}
        assert len(r["final_weights"]) == 25
        assert r["final_success"] is None or 0 <= r["final_success"] <= 1
    for name in ("episodes.csv", "responses.csv", "run0.png", "run0_episode0.gif", "run0_episode0.png", "run0_episode3.gif",
                 "final_states.npz"):
        assert (out / name).stat().st_size > 200, name
        assert name in s["files"]
    lines = (out / "episodes.csv").read_text().splitlines()
    assert lines[0].startswith("seed,expert,episode") and len(lines) == 1 + 2 * 4


def test_several_learning_times_give_one_folder_each_and_the_success_figure(tmp_path):
    out = tmp_path / "sweep"
    assert main(["run", "pair", "--runs", "2", "--t-learn", "30s,1m", "--out", str(out), "--no-render",
                 "--no-progress"]) == 0
    top = json.loads((out / "summary.json").read_text())
    assert [c["t_learn_s"] for c in top["conditions"]] == [30.0, 60.0]
    assert (out / "t_learn_30s" / "summary.json").exists() and (out / "t_learn_1m" / "summary.json").exists()
    assert (out / "success_vs_t_learn.png").stat().st_size > 5000


def test_workers_and_batching_do_not_change_the_numbers(tmp_path):
    args = ["run", "pair", "--runs", "3", "--t-learn", "45s", "--no-render", "--no-progress"]
    assert main(args + ["--out", str(tmp_path / "one")]) == 0
    assert main(args + ["--workers", "2", "--out", str(tmp_path / "two")]) == 0
    one = json.loads((tmp_path / "one" / "summary.json").read_text())["runs"]
    two = json.loads((tmp_path / "two" / "summary.json").read_text())["runs"]
    assert one == two
    alone, _ = run_pairs([1], ["L"], PairConfig(t_learn_s=45.0))
    assert alone[0].responses == [tuple(x) for x in alone[0].responses]
    assert np.allclose(alone[0].final_weights.ravel(), one[1]["final_weights"], rtol=0, atol=0)


@pytest.mark.parametrize("bad, message", [(["--t-learn", "abc"], "not a duration"), (["--t-reset=-3s"], "positive")])
def test_pair_cli_rejects_bad_durations(tmp_path, bad, message, capsys):
    with pytest.raises(SystemExit):
        main(["run", "pair", "--out", str(tmp_path), *bad])
    assert message in capsys.readouterr().err


def test_non_learning_baseline_keeps_weights_and_stays_near_chance():
    runs, finals = run_pairs(range(40, 56), ["R", "L"] * 8, PairConfig(t_learn_s=180.0, learning=False))
    assert np.array_equal(finals.state.w, finals.state.w_init)
    finals = [r.final_success for r in runs if r.final_success is not None]
    assert len(finals) >= 14 and 0.35 < np.mean(finals) < 0.6


def test_learners_acquire_their_experts_direction():
    """A small statistical learning test: 16 pairs (8 R-, 8 L-experts) for 10 minutes.

    Thesis: 0.95 (sd 0.10) at 10 min over 50 pairs; the one model measured 0.86 and 0.82 over 50 (held-out
    seed sets 0 and 100, sd 0.16-0.23: docs/reproduction.md, a known shortfall). With 16 pairs the mean's
    standard error is about 0.05, so > 0.7 fails only if learning is clearly broken (no learning: ~0.5); the
    rewarded pathway's input weight must end above the other in most runs.
    """
    runs, _ = run_pairs(range(200, 216), ["R", "L"] * 8, PairConfig(t_learn_s=600.0))
    finals = [r.final_success for r in runs]
    assert np.mean(finals) > 0.7
    right = [r.final_weights[0, 1] > r.final_weights[0, 2] for r in runs]
    assert sum(ok == (r.expert == "R") for ok, r in zip(right, runs)) >= 13
