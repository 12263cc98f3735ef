"""The thesis programme: every experiment of thesis Chapters 4-6 at the thesis's sizes, and a report.

One sub-folder per experiment, each with its own summary.json, and DIR/report.md putting each of our
statistics beside the thesis's value (``chains.experiments.thesis`` runs it; ``scale`` 0.1 runs a tenth
of the runs, for a quick look).
"""
from __future__ import annotations

import json
from pathlib import Path

from controller.state_io import atomic_write_bytes

from .durations import label
from .thesis_values import (CHAIN_TIMES, PAIR_TIMES, REWARD_CONDITIONS, THESIS_CHAINS, THESIS_PAIRS, THESIS_SOCIETY,
                            THESIS_TABLE_51, condition_folder)

def plan(scale: float) -> list[tuple[str, object]]:
    """The programme at ``scale`` of the thesis's run counts: (sub-folder, the options of its experiment), with the
    defaults' seed, brain and execution (``chains.experiments.thesis`` sets the programme's)."""
    from .durations import seconds
    from .experiments import ChainOptions, EmergenceOptions, LongChainOptions, PairOptions

    n = lambda k: max(2, round(k * scale))  # noqa: E731
    steps = [("pairs", PairOptions(runs=n(50), t_learn_s=tuple(seconds(t) for t in PAIR_TIMES), render=False)),
             ("pairs_no_learning", PairOptions(runs=n(50), t_learn_s=(seconds("12m"),), learning=False, render=False))]
    steps += [(f"chain_{t}", ChainOptions(runs=n(10), generations=10, t_learn_s=seconds(t))) for t in CHAIN_TIMES]
    steps.append(("emergence", EmergenceOptions(runs=n(60), t_learn_s=seconds("60m"))))
    steps += [(condition_folder(r, p), EmergenceOptions(runs=n(20), t_learn_s=seconds("60m"), threshold=0.8,
                                                        da_reward=r, da_punish=p))
              for r, p in REWARD_CONDITIONS]
    steps += [(f"long_chain_{t}", LongChainOptions(runs=n(4), generations=50, t_learn_s=seconds(t)))
              for t in ("12m", "15m")]
    return steps


def write_report(out: Path, summary: dict) -> None:
    """The programme figures and report.md of a finished programme (``summary`` gains the figures' names)."""
    from .programme_figures import draw_programmes
    from .programmes import load_programme

    summary["figures"] = draw_programmes([load_programme(out)], out)
    atomic_write_bytes(out / "report.md", report_markdown(out, summary).encode())


def _load(path: Path):
    return json.loads(path.read_text()) if path.exists() else None


def _minutes(s):
    return "–" if s is None else f"{s / 60:.0f} min"


def _mean_sd(condition: dict) -> str:
    """Mean final success (sd) of a pair condition; no learner responded: no value."""
    m = condition["mean_final_success"]
    return "– (no responses)" if m is None else f"{m:.2f} ({condition['std_final_success']:.2f})"


def _median(summary: dict) -> str:
    """The median discovery time over all pairs; None in a summary means half or more never discovered."""
    return "not reached" if summary["median_s"] is None else _minutes(summary["median_s"])


def report_markdown(out: Path, summary: dict) -> str:
    lines = ["# Thesis programme: our figures beside the thesis's", "",
             f"Scale {summary['scale']:g} of the thesis's sizes; wall time {summary['total_wall_s']:.0f} s.", ""]
    pairs = _load(out / "pairs" / "summary.json")
    base = _load(out / "pairs_no_learning" / "summary.json")
    lines += ["## Isolated pairs (Figs. 4.12, 4.13)", "", "| t_learn | ours: mean (sd) | thesis |", "|---|---|---|"]
    for c in (pairs or {}).get("conditions", []):
        t = label(c["t_learn_s"])
        lines.append(f"| {t} | {_mean_sd(c)} | {THESIS_PAIRS.get(t, '–')} |")
    if base:
        lines.append(f"| no learning (12m) | {_mean_sd(base)} | slightly under 0.5 |")
    lines += ["", "![](pairs/success_vs_t_learn.png)", "", "## Transmission chains (Fig. 5.4)", "",
              "| t_learn | ours: cumulative fail rate, generations 1..9 (10 generations: A0 and 9 learners) | thesis |", "|---|---|---|"]
    for t in CHAIN_TIMES:
        s = _load(out / f"chain_{t}" / "summary.json")
        if s:
            rates = " ".join(f"{x:.1f}" for x in s["fail_rate_by_generation"])
            lines.append(f"| {t} | {rates} | {THESIS_CHAINS.get(t, '–')} |")
    lines += ["", "## Half-life, inheritance R² (Fig. 5.5, Table 5.1) and society type (Table 7.1)", "",
              "| t_learn | half-life ours | R² SR ours / thesis | R² WR (log10) ours / thesis | society ours / thesis |",
              "|---|---|---|---|---|"]
    fmt = lambda v: "–" if v is None else f"{v:.2f}"  # noqa: E731
    for i, t in enumerate(CHAIN_TIMES):
        s = _load(out / f"chain_{t}" / "summary.json")
        if s:
            inh = s["inheritance"]
            lines.append(f"| {t} | {s['half_life'] or '–'} | {fmt(inh['success_r2'])} / {THESIS_TABLE_51['SR'][i]:.2f} | "
                         f"{fmt(inh['weight_ratio_r2_log10'])} / {THESIS_TABLE_51['WR'][i]:.2f} | {s['society_type']} / "
                         f"{THESIS_SOCIETY.get(t, '–')} |")
    lines += ["", "## Emergence (Figs. 6.2, 6.3)", "", "| experiment | discovered | first | median | last | R / L | thesis |",
              "|---|---|---|---|---|---|---|"]
    em = _load(out / "emergence" / "summary.json")
    if em:
        lines.append(f"| 60 naive pairs, 1 h | {em['discovered']}/{len(em['pairs'])} | {_minutes(em['first_s'])} | "
                     f"{_median(em)} | {_minutes(em['last_s'])} | {em['directions']['R']} / "
                     f"{em['directions']['L']} | 60/60; 8, 22, 47 min; 27 / 33 |")
    for r, p in REWARD_CONDITIONS:
        s = _load(out / condition_folder(r, p) / "summary.json")
        if s:
            lines.append(f"| DA_r {r:g}, DA_p {p:g} (80%) | {s['discovered']}/{len(s['pairs'])} | {_minutes(s['first_s'])} | "
                         f"{_median(s)} | {_minutes(s['last_s'])} | {s['directions']['R']} / "
                         f"{s['directions']['L']} | slower with lower reward, stronger punishment |")
    lines += ["", "## Long chains without experts (§6.2)", "",
              "| t_learn | chain | dancing first emerged (generation) | breakdowns | behaviour swaps | thesis |",
              "|---|---|---|---|---|---|"]
    for t in ("12m", "15m"):
        s = _load(out / f"long_chain_{t}" / "summary.json")
        for c in (s or {}).get("chains", []):
            lines.append(f"| {t} | {c['seed']} | {c['emerged_generation']} | {c['breakdowns']} | {c.get('swaps', '–')} | "
                         "emerges at generations 2–5; 15m more stable than 12m, swaps at 12m |")
        if s:
            cats = s["inheritance"]["l_rate_categories"]
            lines.append(f"| {t} | inheritance (Fig. 6.6) | " + ", ".join(f"{k} {v}" for k, v in cats.items())
                         + f" | society {s['society_type']} | | stable > matching; recoveries ≥ drops |")
    figures = summary.get("figures", [])
    if figures:
        lines += ["", "## Figures across the programme", ""] + [f"![]({f})" for f in figures]
    lines += ["", "Figures of each experiment: `pairs/success_vs_t_learn.png`, `chain_*/chains.png` and "
              "`chain_*/inheritance.png`, `emergence*/emergence.png`, `long_chain_*/chains.png`.", ""]
    return "\n".join(lines)
