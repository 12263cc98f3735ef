"""Emergence diagnostics (thesis §6.1.2, Fig. 6.1; docs/metrics.md "Emergence diagnostics")."""
import json

import numpy as np
import pytest

from chains.cli import main
from chains.diagnose import (chosen_pathway_deltas, episode_kinds, example_pairs, first_meeting_delays,
                             first_responses, pair_mechanism, pathway_series, ratio_band_share, summarise_mechanism,
                             weight_deltas, window_rates)
from chains.pair import PairRun
from controller.network import dancer_network

ENDS = [15.0 * k for k in range(1, 41)]          # 40 episodes of 15 s
W0 = dancer_network().initial_weights


def one_per_episode(letters):
    return [(ENDS[k] - 5.0, k, x) for k, x in enumerate(letters)]


def test_episode_kinds_take_dance_over_crash_over_meeting():
    outcomes = [(3.0, 0, "dance", 1.0), (20.0, 1, "crash", -0.5), (33.0, 2, "stall", -0.5),
                (50.0, 3, "crash", -0.5), (52.0, 3, "dance", 1.0)]
    meetings = [(0, 1.4), (1, 16.4), (2, 31.4), (3, 46.4), (4, 61.4)]
    assert episode_kinds(outcomes, meetings, 6) == ["dance", "crash", "crash", "dance", "meeting", "none"]


def test_pathways_and_deltas_from_the_initial_weights():
    w1 = W0.copy()
    w1[0, 1], w1[1, 3] = 3.0, 6.0              # w12, w24: the R pathway
    w2 = w1.copy()
    w2[0, 2] = 2.5                             # w13: the L pathway
    paths = pathway_series([w1, w2])
    np.testing.assert_allclose(paths, [[10.0, 10.0], [18.0, 10.0], [18.0, 12.5]])
    deltas = weight_deltas([w1, w2])
    assert deltas.shape == (2, 5, 5)
    assert deltas[0, 0, 1] == 1.0 and deltas[0, 1, 3] == 1.0 and deltas[1, 0, 2] == 0.5
    assert deltas[1, 0, 1] == 0.0


def test_the_chosen_pathway_is_the_first_r_or_l_response_of_the_episode():
    log = [(1.0, 0, "N"), (2.0, 0, "L"), (3.0, 0, "R"), (16.0, 1, "R"), (31.0, 2, "N")]
    first = first_responses(log, 4)
    assert first == ["L", "R", None, None]
    paths = np.array([[10.0, 10.0], [10.0, 12.0], [11.5, 12.0], [11.0, 11.0], [11.0, 11.0]])
    assert chosen_pathway_deltas(paths, first) == [(2.0, 0.0), (1.5, 0.0), None, None]


def test_a_dance_that_strengthens_only_the_chosen_pathway_is_told_apart():
    """agent0 alternates R, L; each dance raises only the pathway it chose (w12 after R), each crash lowers only
    the one it chose (w13 after L): the summary says chosen +/-, other 0."""
    def move(w, letter, danced):
        w[0, 1 if letter == "R" else 2] += 0.1 if danced else -0.05
        return w
    pair = pair_mechanism(made_pair(["RL"[i % 2] for i in range(10)], move, both_agents=False), ENDS[:10], 15.0)
    chosen = summarise_mechanism([pair])["chosen_pathway_delta_per_episode"]
    assert chosen["dance"]["episodes"] == 5 and chosen["crash"]["episodes"] == 5
    assert chosen["dance"]["chosen"] == pytest.approx(0.1 * W0[1, 3])
    assert chosen["crash"]["chosen"] == pytest.approx(-0.05 * W0[2, 4])
    assert chosen["dance"]["other"] == 0.0 and chosen["crash"]["other"] == 0.0


def test_first_meeting_delays_are_from_each_reset():
    assert first_meeting_delays([(0, 1.4), (2, 31.0)], 15.0) == [1.4, 1.0]


def test_ratio_band_counts_the_ends_inclusive():
    rows = np.array([[10.0, 10.0], [10.0, 12.5], [10.0, 7.9], [10.0, 13.0]])
    assert ratio_band_share(rows) == 0.5
    assert ratio_band_share(np.zeros((0, 2))) is None


def test_window_rates_are_over_the_last_episodes():
    log = [(1.0, 0, "R"), (16.0, 1, "L"), (31.0, 2, "L"), (33.0, 2, "N"), (50.0, 3, "R")]
    rates = window_rates(log, 5, window=2)
    np.testing.assert_allclose(rates, [[1, 0], [0.5, 0.5], [0, 2 / 3], [1 / 3, 1 / 3], [1, 0]])


def made_pair(letters, move, both_agents: bool = True) -> PairRun:
    """agent1 always R, agent0 responding ``letters`` (one per episode): a dance where they agree, a crash where
    not; after each episode the weights become ``move(w, letter, danced)`` (agent0's, and agent1's the same)."""
    run = PairRun(seed=7, expert="learner")
    run.agent0_responses = one_per_episode(letters)
    run.responses = one_per_episode(["R"] * len(letters))
    w = W0.copy()
    for e, x in enumerate(letters):
        run.meetings.append((e, ENDS[e] - 13.6))
        same = x == "R"
        run.outcomes.append((ENDS[e] - 5.0, e, "dance" if same else "crash", 1.0 if same else -0.5))
        w = move(w.copy(), x, same)
        run.agent0_episode_weights.append(w)
        if both_agents:
            run.episode_weights.append(w)
    run.episode_success = [(t, None) for t in ENDS[:len(letters)]]
    return run


def hand_made_pair(dance_gain: float, crash_loss: float) -> PairRun:
    """agent0 alternating R, L for 20 episodes and then R: dance, crash, ..., then dances. The weights of both
    agents move by the given amounts on w12 and w13 (never down to w_min)."""
    def move(w, _letter, danced):
        step = dance_gain if danced else -crash_loss
        w[0, 1] = max(2.0, w[0, 1] + step)
        w[0, 2] = max(2.0, w[0, 2] + step)
        return w
    return made_pair(["RL"[i % 2] if i < 20 else "R" for i in range(40)], move)


def test_mechanism_holds_when_crashes_weaken_as_dances_strengthen():
    pair = pair_mechanism(hand_made_pair(0.1, 0.05), ENDS, 15.0)
    assert pair.discovered_s is not None and pair.discovered_80_s <= pair.discovered_s
    assert pair.episodes == sum(t <= pair.discovered_s for t in ENDS)
    assert pair.kinds["none"] == 0 and pair.kinds["meeting"] == 0
    assert pair.meeting_delays == [pytest.approx(1.4)] * pair.episodes
    summary = summarise_mechanism([pair])
    dance = summary["connection_delta_per_episode"]["dance"]
    crash = summary["connection_delta_per_episode"]["crash"]
    assert dance["w12"] == pytest.approx(0.1) and crash["w12"] == pytest.approx(-0.05)
    assert dance["w24"] == 0.0
    assert summary["crash_to_dance_ratio"] > 1 / 3
    assert summary["mechanism"]["holds"], summary["mechanism"]
    assert summary["no_meeting_share"] == 0.0


def test_mechanism_fails_when_crashes_are_nearly_free():
    summary = summarise_mechanism([pair_mechanism(hand_made_pair(0.1, 0.005), ENDS, 15.0)])
    assert summary["crash_to_dance_ratio"] < 1 / 3
    checks = summary["mechanism"]["checks"]
    assert checks["dance raises the pathways"] and checks["crash lowers the pathways"]
    assert not checks["crash decrease >= 1/3 of dance increase"] and not summary["mechanism"]["holds"]


def test_a_pair_that_never_discovers_is_measured_over_all_episodes():
    run = hand_made_pair(0.1, 0.05)
    run.agent0_responses = one_per_episode(["LR"[i % 2] for i in range(40)])
    pair = pair_mechanism(run, ENDS, 15.0)
    assert pair.discovered_s is None and pair.episodes == 40 and pair.lag_80_90_s is None
    assert example_pairs([pair]) == [0, 0]


def test_diagnose_command_end_to_end(tmp_path):
    out = tmp_path / "diag"
    assert main(["diagnose", "emergence", "--runs", "2", "--t-learn", "3m", "--out", str(out), "--no-progress",
                 "--pair", "start_separation=0.3"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["config"]["pair"]["start_separation"] == 0.3
    assert summary["pairs"] == 2 and summary["pre_discovery_episodes"] == sum(
        p["episodes_before"] for p in summary["per_pair"])
    assert sum(summary["episode_kinds"].values()) == summary["pre_discovery_episodes"]
    assert all((out / f).exists() for f in summary["files"])
    assert "Mechanism (issue 13)" in (out / "report.md").read_text()


def test_diagnose_rejects_unknown_fields(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["diagnose", "emergence", "--out", str(tmp_path), "--pair", "bogus=1"])
    assert "--pair bogus: unknown field" in str(exc.value)
    with pytest.raises(SystemExit) as exc:          # the brain's constants as `run` takes them (chains.flag_types)
        main(["diagnose", "emergence", "--out", str(tmp_path), "--set", "bogus=1"])
    assert exc.value.code == 2 and "argument --set: bogus: unknown brain parameter" in capsys.readouterr().err


def test_diagnose_rejects_a_bad_value(tmp_path):
    with pytest.raises(SystemExit) as exc:
        main(["diagnose", "emergence", "--out", str(tmp_path), "--pair", "start_separation=far"])
    assert "--pair start_separation='far'" in str(exc.value)
