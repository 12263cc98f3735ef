"""Chain metrics against hand-worked examples."""
import math

import pytest

from chains.chain import Chain, ChainAgent, final_rates, tail_rates
from chains.metrics import fail_rate_by_generation
from chains.metrics import categories, half_life, inheritance_points, r2_identity, society_type


def chain(l_rates, initial=None, seed=0):
    agents = [ChainAgent(g + 1, {"R": 1 - l, "L": l, "N": 0.0}, (l if initial == "L" else 1 - l) if initial else None,
                         1.0) for g, l in enumerate(l_rates)]
    return Chain(seed, initial, agents)


def test_half_life():
    assert half_life([0.1, 0.3, 0.5, 0.9]) == 3
    assert half_life([0.0, 0.4]) is None


def test_r2_identity_as_footnote_4():
    # points (0,0), (1,2), (2,1): vertical distances from y = x: 0, 1, -1 -> mean square 2/3;
    # y = 0, 2, 1, mean 1 -> mean square distance from it (1 + 1 + 0)/3 = 2/3 -> R2 = 1 - 1 = 0
    assert r2_identity([(0, 0), (1, 2), (2, 1)]) == pytest.approx(0.0)
    assert r2_identity([(0, 0), (1, 1), (2, 2)]) == pytest.approx(1.0)
    # y = 0, 0, 1 against x = 1, 1, 0: residuals 1, 1, 1 -> 1; spread: mean 1/3 -> (1/9+1/9+4/9)/3 = 2/9
    assert r2_identity([(1, 0), (1, 0), (0, 1)]) == pytest.approx(1 - 1 / (2 / 9))
    assert r2_identity([(1, 1), (1, 1)]) == 1.0            # all at (1, 1): the thesis's 20m SR score
    assert r2_identity([(0.5, 1), (1, 1)]) == -math.inf
    assert r2_identity([(10, 10), (0.1, 1)], log=True) == pytest.approx(1 - ((1 - 0) ** 2 / 2) / 0.25)
    assert r2_identity([]) is None


def test_inheritance_categories():
    pts = [(1.0, 1.0), (0.0, 0.05), (1.0, 0.5), (0.5, 1.0), (0.5, 0.55), (0.3, 0.7), (0.95, 0.0)]
    assert categories(pts) == {"stable": 2, "drops": 2, "recoveries": 1, "probability_matching": 1, "other": 1}


def test_inheritance_points_use_consecutive_generations():
    c = chain([0.5, 0.9, 1.0])
    assert inheritance_points([c], lambda a: a.rates["L"]) == [(0.5, 0.9), (0.9, 1.0)]


def test_society_types_of_table_7_1():
    random = chain([0.5, 0.4, 0.6, 0.5, 0.45])
    stable_emerged = chain([0.5, 0.95, 1.0, 1.0, 1.0])
    broke = chain([0.5, 1.0, 1.0, 1.0, 0.5, 0.4])
    expert_kept = chain([1.0, 1.0, 1.0, 1.0], initial="L")
    expert_broke = chain([1.0, 1.0, 1.0, 0.5], initial="L")
    assert society_type([random]) == "E"
    assert society_type([stable_emerged]) == "B"
    assert society_type([stable_emerged, broke]) == "A"
    assert society_type([expert_kept]) == "D"
    assert society_type([expert_broke]) == "C"


def test_chain_statistics_are_on_the_section_4_2_1_rates():
    """An R-expert chain whose learner's raw share of the last 2 minutes differs from its §4.2.1 rates.

    t_learn 3 min, episode ends every 15 s; the window (60, 180] holds the ends 75, 90, ..., 180.
    The learner gives 12 R by 60 s, then L at 70, 100 and 130 s and nothing after. After each episode
    its last 10 responses are: 75, 90 s: 9 R, 1 L; 105, 120 s: 8 R, 2 L; 135 .. 180 s (4 ends): 7 R, 3 L.
    Its §4.2.1 rate of R is (2 * 0.9 + 2 * 0.8 + 4 * 0.7) / 8 = 0.775; of L 0.225.
    Its raw share over (60, 180] is 3 L of 3: R 0, L 1.
    """
    log = [(float(t), t // 15, "R") for t in range(5, 61, 5)] + [(float(t), t // 15, "L") for t in (70, 100, 130)]
    ends = [15.0 * k for k in range(1, 13)]
    rates = final_rates(log, ends, 180.0, 120.0)
    assert rates == pytest.approx({"R": 0.775, "L": 0.225, "N": 0.0})
    raw = tail_rates(log, 180.0, 120.0)
    assert raw == {"R": 0.0, "L": 1.0, "N": 0.0}

    def one_agent_chain(r):
        return Chain(0, "R", [ChainAgent(1, r, r["R"], 1.0)])

    # §4.2.1: success 0.775 >= 0.6, so not failed; no direction at 0.9, so not dancing
    assert fail_rate_by_generation([one_agent_chain(rates)]) == [0.0]
    assert one_agent_chain(rates).emerged_generation is None
    # the raw share would have called it failed at generation 1 and dancing L
    assert fail_rate_by_generation([one_agent_chain(raw)]) == [1.0]
    assert one_agent_chain(raw).emerged_generation == 1
