"""The log-likelihoods of bench/search_one_model.py: higher where our samples look like the thesis's figures."""
import importlib.util
import math
import sys
from pathlib import Path

import pytest

pytest.importorskip("scipy")
BENCH = Path(__file__).resolve().parents[1] / "bench"
sys.path.insert(0, str(BENCH))
spec = importlib.util.spec_from_file_location("search_one_model", BENCH / "search_one_model.py")
search = importlib.util.module_from_spec(spec)
spec.loader.exec_module(search)


def minutes(values):
    return [v * 60.0 for v in values]


def test_fig62_likelihood_prefers_the_thesis_spread():
    thesis_like = minutes([8 + 14 * k / 30 for k in range(30)] + [22 + 25 * k / 30 for k in range(30)])
    too_fast = minutes([5 + 10 * k / 60 for k in range(60)])
    assert search.ll_fig62(thesis_like, 60) > search.ll_fig62(too_fast, 60) + 20
    half_never = thesis_like[:30] + [None] * 30
    assert search.ll_fig62(thesis_like, 60) > search.ll_fig62(half_never, 60)


def test_fig63_likelihood_rewards_all_discovering_and_the_orderings():
    fast, slow = minutes([10 + k / 2 for k in range(20)]), minutes([30 + k / 2 for k in range(20)])
    slowest = minutes([40 + k / 2 for k in range(20)])
    ordered, parts = search.ll_fig63([fast, slow, slow, slowest], 20)
    assert parts["lower reward slower at DA_p -0.5"] == pytest.approx(math.log(401 / 401))
    assert parts["all found (1.0, -0.5)"] == pytest.approx(20 * math.log(20.5 / 21))
    reversed_, _ = search.ll_fig63([slowest, slow, slow, fast], 20)
    missing, _ = search.ll_fig63([fast, slow, slow, slowest[:10] + [None] * 10], 20)
    assert ordered > reversed_ and ordered > missing


def test_vat_and_pair_likelihoods():
    assert search.ll_vat(10, 10, [8.0] * 10) > search.ll_vat(5, 10, [8.0] * 10)
    assert search.ll_vat(10, 10, [8.0] * 10) > search.ll_vat(10, 10, [4.0] * 9 + [None])
    on_target = {m: [v - 0.01, v + 0.01] * 10 for m, v in search.THESIS_PAIRS.items()}
    off_target = {m: [v - 0.11, v - 0.09] * 10 for m, v in search.THESIS_PAIRS.items()}
    assert search.ll_pairs(on_target) > search.ll_pairs(off_target)
