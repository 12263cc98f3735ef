"""`python -m chains pool`: several thesis programmes side by side and pooled, from hand-made summaries;
and the exact tests it uses (chains/stats.py) against values worked out by hand or with scipy."""
import json

import pytest

from chains.cli import main
from chains.pool_command import pool_markdown
from chains.programmes import ProgrammeError, load_programme
from chains.stats import binomial_p, sign_test, wilson_interval


def test_exact_tests():
    assert sign_test(9, 1) == pytest.approx(22 / 1024)           # 2 * (1 + 10) / 2^10
    assert sign_test(5, 5) == 1.0 and sign_test(0, 0) == 1.0
    assert binomial_p(4, 10, 0.25) == pytest.approx(0.2804384, rel=1e-6)   # scipy.stats.binomtest(4, 10, 0.25)
    assert binomial_p(0, 10, 0.05) == pytest.approx(1.0)          # 0 is the likeliest count at p = 0.05
    assert binomial_p(10, 10, 0.5) == pytest.approx(2 / 1024)
    lo, hi = wilson_interval(5, 20)                                # scipy: 0.111862, 0.468701
    assert lo == pytest.approx(0.111862, abs=1e-5) and hi == pytest.approx(0.468701, abs=1e-5)
    with pytest.raises(ValueError):
        binomial_p(11, 10, 0.5)


def write(path, data):
    path.mkdir(parents=True)
    (path / "summary.json").write_text(json.dumps(data))


def agent(g, success, ratio, l_rate=0.0):
    return {"generation": g, "rates": {"R": 1 - l_rate, "L": l_rate, "N": 0.0}, "success": success, "weight_ratio": ratio}


def programme(root, seed, failing, times):
    """A `run thesis` directory holding a 12-minute chain set, pairs at 5 min and a Fig. 6.3 condition."""
    chains = [{"seed": seed + i, "initial": "R", "emerged_generation": 1, "breakdowns": 0, "swaps": 0,
               "agents": [agent(1, 1.0, 0.1), agent(2, 0.5 if i < failing else 1.0, 0.1)]} for i in range(4)]
    write(root / "chain_12m", {"seed": seed, "chains": chains})
    write(root / "pairs" / "t_learn_5m", {"seed": seed, "runs": [{"final_success": x} for x in (0.5, 1.0)]})
    write(root / "emergence_da1_-0.5", {"seed": seed,
                                        "pairs": [{"seed": seed + i, "discovered_s": t, "direction": "R"}
                                                  for i, t in enumerate(times)]})
    write(root / "emergence_da1_-1", {"seed": seed,
                                      "pairs": [{"seed": seed + i, "discovered_s": None if t is None else t + 60,
                                                 "direction": "R"} for i, t in enumerate(times)]})
    return root


def test_pool_counts_chains_pairs_and_paired_conditions_over_all_seed_sets(tmp_path):
    a = programme(tmp_path / "a", 0, failing=1, times=[300.0, 600.0])
    b = programme(tmp_path / "b", 100, failing=2, times=[900.0, None])
    md = pool_markdown([load_programme(a), load_programme(b)])
    assert "Seed sets (`run thesis --seed`): 0, 100." in md
    assert "| 5m | 0.75 / 0.75 | 0.75 (0.25), 4 | 0.65 (0.17) |" in md
    # 1 of 4 and 2 of 4 failed at generation 2 -> pooled 3 of 8; p of the thesis's 4 of 10 under p = 3/8
    p = binomial_p(4, 10, 3 / 8)
    assert f"| 12m | 1 of 4 / 2 of 4 | 0.00 / 0.38 / 0.38 (3 of 8) | 0.14–0.69 | 4 of 10 failed by generation 9 | {p:.2g} |" in md
    # every pair later under -1 (by one minute; the undiscovered one stays undiscovered: a tie)
    assert "| (1, -0.5) → (1, -1) | 3 | 0 | 1 | 0.25 | stronger punishment slows |" in md
    assert p == pytest.approx(1.0)          # 4 of 10 is the likeliest count at p = 3/8
    # discovered at 5, 10, 15 min and never: median 12.5, quartiles 8.75 and (inclusive, the never as latest) not reached
    assert "| 1, -0.5 | 7.5 / not reached | 3/4 | 5.0 | 8.8 to not reached | 12.5 | 15.0 | 0.75 |" in md


def test_pool_refuses_a_directory_without_summaries(tmp_path):
    with pytest.raises(ProgrammeError, match="no sub-experiment summary.json"):
        load_programme(tmp_path)
    with pytest.raises(SystemExit, match="error: .*no sub-experiment"):
        main(["pool", str(tmp_path)])


def test_pool_writes_its_report_and_the_pooled_figures(tmp_path):
    a = programme(tmp_path / "a", 0, failing=0, times=[300.0, 600.0])
    b = programme(tmp_path / "b", 100, failing=2, times=[900.0, None])
    out = tmp_path / "report" / "pooled.md"
    out.parent.mkdir()
    assert main(["pool", str(a), str(b), "--out", str(out)]) == 0
    text = out.read_text()
    assert text.startswith("# Thesis programme pooled over 2 seed sets")
    # the chains and the reward conditions are there, the naive-pair Fig. 6.2 is not
    for name in ("pooled_fig5_4_fail_rate.png", "pooled_fig5_5_half_life.png", "pooled_table5_1_r2.png",
                 "pooled_fig6_3_reward_conditions.png"):
        assert (out.parent / name).stat().st_size > 10_000 and f"![]({name})" in text
    assert not (out.parent / "pooled_fig6_2_emergence.png").exists()


def test_pool_refuses_the_same_programme_twice_and_overlapping_seed_sets(tmp_path, capsys):
    a = programme(tmp_path / "a", 0, failing=1, times=[300.0, 600.0])
    overlapping = programme(tmp_path / "b", 2, failing=1, times=[300.0, 600.0])     # chains 2..5 against 0..3
    for dirs in ([a, a], [a, overlapping]):
        with pytest.raises(SystemExit, match=r"repeats .* run\(s\) of .*counted twice|count those runs twice"):
            main(["pool", *map(str, dirs)])
    assert capsys.readouterr().out == ""


def test_pool_refuses_mixed_configurations_unless_allowed_and_then_labels_them(tmp_path, capsys):
    a = programme(tmp_path / "a", 0, failing=1, times=[300.0, 600.0])
    b = programme(tmp_path / "b", 100, failing=2, times=[900.0, None])
    for root, w_max, runs in ((a, 10.0, 4), (b, 5.0, 8)):
        path = root / "chain_12m" / "summary.json"
        summary = json.loads(path.read_text())
        summary["config"] = {"brain": {"w_max": w_max}, "runs": runs, "workers": runs}
        path.write_text(json.dumps(summary))
    with pytest.raises(SystemExit, match=r"differ in chain_12m: brain.w_max: 10.0 / 5.0; runs: 4 / 8.*--allow-mixed"):
        main(["pool", str(a), str(b)])
    assert main(["pool", str(a), str(b), "--allow-mixed"]) == 0
    md = capsys.readouterr().out
    assert "## Warning: mixed configurations" in md and "brain.w_max: 10.0 / 5.0" in md and "workers" not in md


def test_pool_refuses_an_out_it_cannot_write_before_drawing(tmp_path):
    a = programme(tmp_path / "a", 0, failing=1, times=[300.0, 600.0])
    b = programme(tmp_path / "b", 100, failing=2, times=[900.0, None])
    (tmp_path / "file").write_text("x")
    for out, words in ((tmp_path / "file" / "pooled.md", "is a file"), (tmp_path, "is a directory")):
        with pytest.raises(SystemExit, match=f"^error: --out .*{words}"):
            main(["pool", str(a), str(b), "--out", str(out)])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a", "b", "file"]
