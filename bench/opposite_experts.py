"""Does a reading keep the task? Opposite experts must crash (thesis lines 544-546: "If they try to turn around
each other in opposite directions (L-R or R-L), then they crash, failing the task").

For each of a study's best trials that meet the mechanism (or the experiments' defaults), 40 R-L and 40 L-R
expert pairs run 1 minute (4 episodes each, seeds 500-539, as tests/test_behaviours.py's expert pairs do), and
the share of the episodes with a meeting that end judged a crash is printed. The one model of sessions 13-15
keeps about 0.9 of them; study one-model-v9's short back-offs (0.4 s) keep about a third: the robots back off
before their bodies touch, come back, and part again without a judged contact, so a wrong turn goes unpunished
(docs/reproduction.md, "Study v9").

    python bench/opposite_experts.py                                  # the experiments' defaults
    python bench/opposite_experts.py --study one-model-v9 --top 25    # a study's best trials
"""
from __future__ import annotations

import argparse
import collections
import sys
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from calibrate_emergence import pair_config  # noqa: E402
from chains.pair import run_pairs  # noqa: E402

SEEDS = range(500, 540)


def crash_share(overrides: dict) -> tuple[float, float]:
    """Per order (R-L, L-R): the share of met episodes whose last verdict is a crash."""
    shares = []
    for a, b in (("R", "L"), ("L", "R")):
        runs, _ = run_pairs(SEEDS, [a] * len(SEEDS), pair_config(overrides, t_learn_s=60.0), None,
                            partners=[b] * len(SEEDS))
        met = crashed = 0
        for run in runs:
            verdicts = collections.defaultdict(list)
            for _, episode, kind, _ in run.outcomes:
                verdicts[episode].append(kind)
            for episode in {e for e, _ in run.meetings}:
                met += 1
                crashed += bool(verdicts[episode]) and verdicts[episode][-1] == "crash"
        shares.append(crashed / met if met else float("nan"))
    return shares[0], shares[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--study", help="a study of bench/one_model_study.jsonl (default: the defaults only)")
    parser.add_argument("--journal", default=str(Path(__file__).with_name("one_model_study.jsonl")))
    parser.add_argument("--top", type=int, default=10)
    args = parser.parse_args()
    if args.top < 1:
        parser.error("--top must be at least 1")
    print("| trial | search objective | opposite experts: met episodes ending in a crash (R-L, L-R) |")
    print("|---|---|---|")
    print("| the experiments' defaults | – | {:.2f}, {:.2f} |".format(*crash_share({})), flush=True)
    if not args.study:
        return
    import optuna
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend
    from search_one_model import trial_overrides

    warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    try:
        study = optuna.load_study(study_name=args.study, storage=JournalStorage(JournalFileBackend(args.journal)))
    except KeyError:
        raise SystemExit(f"opposite_experts.py: no study {args.study!r} in {args.journal}") from None
    done = [t for t in study.trials if t.state.name == "COMPLETE" and t.user_attrs["result"]["mechanism"]["holds"]]
    for t in sorted(done, key=lambda t: -t.value)[:args.top]:
        print("| {} | {:.1f} | {:.2f}, {:.2f} |".format(t.number, t.value, *crash_share(trial_overrides(t))),
              flush=True)


if __name__ == "__main__":
    main()
