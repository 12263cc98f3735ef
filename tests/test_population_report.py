"""bench/population_report.py and bench/population_chains.py: the analyses of docs/populations.md, on
hand-made runs whose answers are known."""
import importlib.util
import sys
from pathlib import Path

import numpy as np

BENCH = Path(__file__).resolve().parents[1] / "bench"


def load(name):
    sys.path.insert(0, str(BENCH))
    spec = importlib.util.spec_from_file_location(name, BENCH / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


report = load("population_report")
chains_cmp = load("population_chains")


def run_record(prefs_by_sample, agents_by_sample, adult="1", xy_mm=None, n=None, sample_s=30.0):
    """A bench/population_grid.py row with only what the persistence analysis reads."""
    n = n or len(prefs_by_sample[0])
    snaps = []
    for k, (prefs, agents) in enumerate(zip(prefs_by_sample, agents_by_sample)):
        xs = [p[0] for p in xy_mm] if xy_mm else [100 * i for i in range(n)]
        ys = [p[1] for p in xy_mm] if xy_mm else [0] * n
        snaps.append([(k + 1) * sample_s, list(agents), prefs, adult * n, xs, ys])
    return {"n": n, "snapshots": snaps}


def test_spells_flips_and_longest_spell_of_the_majority():
    # 3 adults, the majority R for 4 samples, then L for 2: one flip; the R spell lasts 4 samples of 30 s
    prefs = ["RRL", "RRL", "RRN", "RRL", "LLR", "LLL"]
    snaps = report.Snapshots(run_record(prefs, [[0, 1, 2]] * 6))
    m = snaps.measures(np.ones(snaps.n_agents, dtype=np.int64), lifetime_s=60.0)
    span = 180.0 - 30.0                                  # from half a lifetime to the last sample
    assert m["flips"] == 1 / (span / 60.0)
    assert m["longest"] == 120.0 / 60.0


def test_inheritance_from_the_samples_and_its_swap_symmetry():
    # agent 3 is born on slot 2 after sample 1 into an R majority and dies R (after sample 3); agent 4 takes
    # its slot and lives to the end (not counted)
    prefs = ["RRL", "RRL", "RRR", "RRR", "RRL"]
    agents = [[0, 1, 2], [0, 1, 2], [0, 1, 3], [0, 1, 3], [0, 1, 4]]
    snaps = report.Snapshots(run_record(prefs, agents))
    assert list(snaps.heir) == [3]
    keep = snaps.measures(np.ones(snaps.n_agents, dtype=np.int64), 60.0)
    assert keep["inherit"] == (1, 1)
    assert abs(keep["lean"] - (1 / 3 + 1 / 3 + 1 + 1 + 1 / 3) / 5) < 1e-12     # the adults' mean (R - L) / (R + L)
    # swapping every agent swaps every direction: nothing measured changes but the side the run leans to
    swapped = snaps.measures(-np.ones(snaps.n_agents, dtype=np.int64), 60.0)
    assert swapped.pop("signed_lean") == -keep["signed_lean"]
    assert swapped == {k: v for k, v in keep.items() if k != "signed_lean"}
    # swapping the heir alone makes it disagree with the majority it was born into
    swap = np.ones(snaps.n_agents, dtype=np.int64)
    swap[3] = -1
    assert snaps.measures(swap, 60.0)["inherit"] == (0, 1)


def test_border_share_counts_only_neighbouring_adults_with_a_direction():
    # agents 0 and 1 are 10 cm apart and differ; agent 2 is 2 m away; the border is 1, or 0 when 1 is swapped
    prefs = ["RLR"] * 3
    snaps = report.Snapshots(run_record(prefs, [[0, 1, 2]] * 3, xy_mm=[(0, 0), (100, 0), (2000, 0)]))
    assert snaps.measures(np.ones(3, dtype=np.int64), 60.0)["border"] == 1.0
    assert snaps.measures(np.array([1, -1, 1]), 60.0)["border"] == 0.0


def test_chain_fidelity_follows_the_teacher_down_the_chain():
    summary = {"chains": [
        {"initial": "R", "agents": [{"generation": 1, "rates": {"R": 0.9, "L": 0.1, "N": 0.0}},
                                    {"generation": 2, "rates": {"R": 0.2, "L": 0.8, "N": 0.0}},
                                    {"generation": 3, "rates": {"R": 0.3, "L": 0.7, "N": 0.0}}]},
        {"initial": "L", "agents": [{"generation": 1, "rates": {"R": 0.6, "L": 0.4, "N": 0.0}}]}]}
    by_gen, matches, total = chains_cmp.chain_fidelity(summary)
    # chain 1: R->R match, R->L no, L->L match; chain 2: L->R no
    assert by_gen == {1: (1, 2), 2: (0, 1), 3: (1, 1)}
    assert (matches, total) == (2, 4)
