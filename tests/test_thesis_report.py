"""The `run thesis` report (chains/thesis_command.py) from hand-made sub-experiment summaries."""
import json

from chains.thesis_command import report_markdown


def write(path, data):
    path.mkdir(parents=True)
    (path / "summary.json").write_text(json.dumps(data))


def emergence_summary(median_s, discovered=2, n=3):
    return {"pairs": [{"seed": i, "discovered_s": None, "direction": None} for i in range(n)],
            "discovered": discovered, "first_s": 300.0, "median_s": median_s, "last_s": 3000.0,
            "directions": {"R": 1, "L": 1}}


def test_report_shows_medians_over_all_pairs_and_the_long_chains_swaps(tmp_path):
    write(tmp_path / "emergence", emergence_summary(900.0))
    write(tmp_path / "emergence_da0.5_-1", emergence_summary(None, discovered=1))
    agents = [{"generation": g, "rates": {"R": 1.0, "L": 0.0, "N": 0.0}, "success": None, "weight_ratio": 0.2}
              for g in (1, 2)]
    write(tmp_path / "long_chain_12m", {
        "chains": [{"seed": 7, "initial": None, "emerged_generation": 2, "breakdowns": 3, "swaps": 1, "agents": agents}],
        "inheritance": {"l_rate_categories": {"stable": 5, "drops": 1}}, "society_type": "A"})
    md = report_markdown(tmp_path, {"scale": 1.0, "total_wall_s": 12.0})
    assert "| 60 naive pairs, 1 h | 2/3 | 5 min | 15 min | 50 min | 1 / 1 |" in md
    assert "| DA_r 0.5, DA_p -1 (80%) | 1/3 | 5 min | not reached | 50 min |" in md      # half never discovered
    assert "| 12m | 7 | 2 | 3 | 1 | emerges at generations 2–5" in md
    assert "| 12m | inheritance (Fig. 6.6) | stable 5, drops 1 | society A | |" in md
    assert "generations 1..9 (10 generations: A0 and 9 learners)" in md
