"""The `run thesis` report (chains/thesis.py) from hand-made sub-experiment summaries."""
import json

from chains.thesis import report_markdown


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


def test_run_thesis_end_to_end_on_a_tiny_plan(tmp_path, monkeypatch):
    """The programme runner itself, on a plan of the thesis's shape with tiny sizes: every sub-experiment's
    summary, the report and the programme figures (Figs. 5.4, 5.5, 6.2, 6.3, Table 5.1)."""
    from chains import thesis
    from chains.cli import main
    from chains.experiments import ChainOptions, EmergenceOptions, LongChainOptions, PairOptions

    def tiny(scale):
        return [("pairs", PairOptions(runs=2, t_learn_s=(60.0, 120.0), render=False)),
                ("chain_1m", ChainOptions(runs=2, generations=3, t_learn_s=60.0)),
                ("chain_2m", ChainOptions(runs=2, generations=3, t_learn_s=120.0)),
                ("emergence", EmergenceOptions(runs=2, t_learn_s=180.0)),
                ("emergence_da1_-0.5", EmergenceOptions(runs=2, t_learn_s=180.0, threshold=0.8)),
                ("long_chain_12m", LongChainOptions(runs=2, generations=3, t_learn_s=60.0))]

    monkeypatch.setattr(thesis, "plan", tiny)
    monkeypatch.setattr(thesis, "CHAIN_TIMES", ["1m", "2m"])
    out = tmp_path / "thesis"
    assert main(["run", "thesis", "--out", str(out), "--no-progress"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["wall_s"]) == {name for name, _ in tiny(1)}
    report = (out / "report.md").read_text()
    for name in ("fig5_4_fail_rate.png", "fig5_5_half_life.png", "table5_1_r2.png", "fig6_2_emergence.png",
                 "fig6_3_reward_conditions.png"):
        assert name in summary["figures"] and (out / name).stat().st_size > 10_000 and f"![]({name})" in report
    assert "| 1m | " in report and "| 12m | " in report       # a chain row and a long-chain row
