"""Brain-in-a-vat reproduction (thesis §4.1.3, Fig. 4.8), statistically over seeds.

Thesis: w12 reaches w_max "around t = 8 m" and the rate of "R" climbs from
about that of "L" to 100%. On the one model (the brain of every experiment,
docs/model.md) the climb holds, but w_max comes at ~5.5 min and about one run
in four stays below 100 % in the last minute: known misses, marked as such; the
assertions are on the distribution over 20 seeds per direction.
"""
import json
import statistics

import numpy as np
import pytest

from chains.cli import main
from chains.vat import VatConfig, response_rates, run_vat

SEEDS = range(100, 120)


@pytest.fixture(scope="module", params=["R", "L"])
def learned(request):
    runs, brain = run_vat(SEEDS, [request.param] * len(SEEDS), VatConfig(minutes=10))
    return request.param, runs


def test_rewarded_response_climbs_to_100_percent(learned):
    rewarded, runs = learned
    first = [response_rates(r.responses, 0, 60)[rewarded] for r in runs]
    last = [response_rates(r.responses, 540, 600)[rewarded] for r in runs]
    assert 0.35 < statistics.fmean(first) < 0.65          # starts near chance
    assert statistics.fmean(last) > 0.9
    # measured 0.73 per run over 600 seeds per direction (docs/model.md, decision 1): the binomial 5th percentile of
    # 20 such runs is 11
    assert sum(x == 1.0 for x in last) >= 0.55 * len(runs)


@pytest.mark.xfail(strict=True, reason="a known miss of the one model: its noise, measured through the current "
                   "weights, keeps about one run in four below 100 % in the last minute (docs/model.md, decision 1)")
def test_nine_of_ten_runs_reach_100_percent(learned):
    rewarded, runs = learned
    last = [response_rates(r.responses, 540, 600)[rewarded] for r in runs]
    assert sum(x == 1.0 for x in last) >= 0.9 * len(runs)       # §4.1.3 read as "at least 9 of every 10 seeds"


def test_the_rewarded_pathway_is_the_first_to_reach_w_max(learned):
    rewarded, runs = learned
    expected = "w12" if rewarded == "R" else "w13"
    assert sum(r.first_wmax_weight == expected for r in runs) >= 0.8 * len(runs)
    assert all(r.t_wmax_s is not None for r in runs)


@pytest.mark.xfail(strict=True, reason="a known miss of the one model: with the embodied experiments' dy unit "
                   "(31.5 ms) the first weight reaches w_max at ~5.5 min, not ~8 (docs/reproduction.md, the one-model table)")
def test_rewarded_pathway_reaches_w_max_around_8_minutes(learned):
    rewarded, runs = learned
    times = [r.t_wmax_s / 60 if r.t_wmax_s is not None else np.inf for r in runs]
    assert 6.5 <= statistics.median(times) <= 9.5


def test_without_learning_responses_stay_at_chance():
    runs, brain = run_vat(SEEDS, ["R"] * len(SEEDS), VatConfig(minutes=5, learning=False))
    rates = [response_rates(r.responses, 0, 300) for r in runs]
    r_rate = statistics.fmean(x["R"] for x in rates)
    n_rate = statistics.fmean(x["N"] for x in rates)
    assert 0.40 < r_rate < 0.55 and n_rate < 0.1
    assert np.array_equal(brain.state.w, brain.state.w_init)
    assert all(r.t_wmax_s is None for r in runs)


def test_cli_writes_summary_figure_states_and_is_reproducible(tmp_path, capsys):
    args = ["run", "vat", "--runs", "3", "--seed", "4", "--minutes", "2", "--rewarded", "both", "--no-progress"]
    assert main(args + ["--out", str(tmp_path / "a")]) == 0
    assert main(args + ["--out", str(tmp_path / "b")]) == 0
    a = json.loads((tmp_path / "a" / "summary.json").read_text())
    b = json.loads((tmp_path / "b" / "summary.json").read_text())
    assert a["runs"] == b["runs"]
    assert [r["seed"] for r in a["runs"]] == [4, 5, 6] and [r["rewarded"] for r in a["runs"]] == ["R", "L", "R"]
    for run in a["runs"]:
        assert set(run["rates_last_minute"]) == {"R", "L", "N"}
        assert abs(sum(run["rates_last_minute"].values()) - 1) < 1e-9
        assert run["t_wmax_s"] is None or run["t_wmax_s"] > 0
    assert a["config"]["brain"]["tau_c"] == 2.0 and a["versions"]["numpy"]
    for name in ("vat.png", "runs.csv", "responses.csv", "final_states.npz"):
        assert (tmp_path / "a" / name).stat().st_size > 1000 or name == "runs.csv"
    from controller.brain import Brain
    assert Brain.load(tmp_path / "a" / "final_states.npz").n_agents == 3
    assert "reached" in capsys.readouterr().out


@pytest.mark.parametrize("bad, message", [
    (["--set", "tau_c=abc"], "expected a float"),
    (["--set", "nonsense=1"], "unknown brain parameter"),
    (["--set", "tau_c=-1"], "tau_c must be > 0"),
    (["--minutes", "0.5"], "at least 1"),
])
def test_cli_rejects_bad_input_with_a_clear_message(tmp_path, bad, message, capsys):
    with pytest.raises(SystemExit) as stop:
        main(["run", "vat", "--out", str(tmp_path), "--no-progress", *bad])
    assert stop.value.code == 2 and message in capsys.readouterr().err
