"""Figures that span a whole thesis programme (or several pooled): Figs. 5.4, 5.5, 6.2 + 6.3 and Table 5.1.

Each sub-experiment draws its own figures; these put the learning times or reward conditions side by
side as the thesis's figures do, with the thesis's values marked where it states them. Used by
`run thesis` (one programme) and `pool` (several).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from . import metrics
from .figures import plt, save
from .programmes import chain_sets, pooled_discovery_times
from .thesis_values import CHAIN_TIMES, REWARD_CONDITIONS, THESIS_EMERGENCE, THESIS_TABLE_51, condition_folder

FILES = {"fail_rate": "fig5_4_fail_rate.png", "half_life": "fig5_5_half_life.png",
         "emergence": "fig6_2_emergence.png", "conditions": "fig6_3_reward_conditions.png",
         "r2": "table5_1_r2.png"}


def fail_rate_figure(rates: dict, path: Path, title: str) -> None:
    """Fig. 5.4: cumulative share of chains failed by each generation, one line per learning time."""
    fig, ax = plt.subplots(figsize=(7, 4.2))
    colours = plt.cm.viridis(np.linspace(0, 0.9, max(len(rates), 1)))
    for colour, (t, series) in zip(colours, rates.items()):
        ax.plot(range(1, len(series) + 1), series, marker="o", ms=3, color=colour, label=t)
    ax.set_xlabel("generation")
    ax.set_ylabel("share of chains failed (cumulative)")
    ax.set_ylim(-0.02, 1.02)
    ax.legend(title="t_learn", fontsize=8, ncol=2)
    ax.set_title(title, fontsize=10)
    save(fig, path)


def half_life_figure(half_lives: dict, n_generations: int, path: Path, title: str) -> None:
    """Fig. 5.5: the generation by which half of the chains had failed; 'none' drawn above the chain's end."""
    fig, ax = plt.subplots(figsize=(6, 3.8))
    times = list(half_lives)
    values = [half_lives[t] if half_lives[t] is not None else n_generations + 1 for t in times]
    bars = ax.bar(times, values, color=["tab:blue" if half_lives[t] is not None else "0.8" for t in times])
    for bar, t in zip(bars, times):
        if half_lives[t] is None:
            ax.text(bar.get_x() + bar.get_width() / 2, bar.get_height(), "none", ha="center", va="bottom", fontsize=8)
    ax.set_xlabel("t_learn")
    ax.set_ylabel("half-life (generations)")
    ax.set_title(title, fontsize=10)
    save(fig, path)


def discovery_figure(curves: dict, t_max_s: float, path: Path, title: str, thesis_marks: bool = True) -> None:
    """Figs. 6.2 and 6.3: share of pairs that discovered dancing by each time, one curve per condition.

    ``curves``: label -> discovery times in seconds (None: never), one entry per pair.
    """
    fig, ax = plt.subplots(figsize=(7, 4.2))
    grid = np.linspace(0, t_max_s, 300)
    for name, times in curves.items():
        found = np.array([t for t in times if t is not None])
        ax.plot(grid / 60, [(found <= g).sum() / len(times) for g in grid], lw=2, label=f"{name} ({len(times)} pairs)")
    if thesis_marks:
        th = THESIS_EMERGENCE
        ax.scatter([th["first_min"], th["median_min"], th["last_min"]], [1 / 60, 0.5, 1.0], color="k", marker="x", zorder=5,
                   label="thesis Fig. 6.2: first, half, all")
    ax.set_xlabel("interaction time (min)")
    ax.set_ylabel("share of pairs that discovered dancing")
    ax.set_ylim(-0.02, 1.02)
    ax.legend(fontsize=8)
    ax.set_title(title, fontsize=10)
    save(fig, path)


def r2_figure(times: list, ours: dict, thesis: dict, path: Path, title: str) -> None:
    """Table 5.1: R² of the identity line against t_learn, success rate and weight ratio, ours and thesis's.

    ``ours``/``thesis``: {"SR": [...], "WR": [...]} aligned with ``times`` (None: not defined).
    """
    fig, ax = plt.subplots(figsize=(7, 4.2))
    x = np.arange(len(times))
    for key, colour, name in (("SR", "tab:orange", "success rate"), ("WR", "tab:blue", "weight ratio (log10)")):
        ax.plot(x, [np.nan if v is None else v for v in ours[key]], marker="o", color=colour, label=f"ours: {name}")
        ax.plot(x, thesis[key], marker="s", ls="--", color=colour, alpha=0.6, label=f"thesis: {name}")
    ax.axhline(0, color="k", lw=0.6)
    ax.set_xticks(x, times)
    ax.set_xlabel("t_learn")
    ax.set_ylabel("R² of y = x (footnote 4)")
    ax.set_ylim(max(-3.0, ax.get_ylim()[0]), 1.1)
    ax.legend(fontsize=8)
    ax.set_title(title, fontsize=10)
    save(fig, path)


def draw_programmes(programmes, out: Path, prefix: str = "", what: str = "") -> list[str]:
    """Every figure above from one or several programmes (their records pooled); returns the file names.

    ``programmes``: sub-experiment summaries by folder name (chains.programmes.load_programme).
    """
    out, written = Path(out), []
    what = what or (f"{len(programmes)} programmes pooled" if len(programmes) > 1 else "")
    suffix = f" ({what})" if what else ""

    def name(key):
        written.append(prefix + FILES[key])
        return out / written[-1]

    chains_by_t = {t: [c for s in chain_sets(programmes, f"chain_{t}") for c in s] for t in CHAIN_TIMES}
    chains_by_t = {t: c for t, c in chains_by_t.items() if c}
    rates = {t: metrics.fail_rate_by_generation(c) for t, c in chains_by_t.items()}
    rates = {t: r for t, r in rates.items() if r}
    if rates:
        n_chains = {t: sum(1 for x in chains_by_t[t] if x.initial) for t in rates}
        fail_rate_figure(rates, name("fail_rate"),
                         f"Fig. 5.4: chains failed by generation ({max(n_chains.values())} chains per t_learn"
                         + (f", {what})" if what else ")"))
        half_life_figure({t: metrics.half_life(r) for t, r in rates.items()}, max(len(r) for r in rates.values()),
                         name("half_life"), f"Fig. 5.5: half-life of the chains{suffix}")
        ours = {"SR": [], "WR": []}
        for t in CHAIN_TIMES:
            chains = chains_by_t.get(t, [])
            ours["SR"].append(metrics.r2_identity(metrics.inheritance_points(chains, lambda a: a.success)))
            ours["WR"].append(metrics.r2_identity(metrics.inheritance_points(chains, lambda a: a.weight_ratio), log=True))
        r2_figure(CHAIN_TIMES, ours, THESIS_TABLE_51, name("r2"), f"Table 5.1: inheritance R²{suffix}")
    emergence = pooled_discovery_times(programmes, "emergence")
    if emergence:
        discovery_figure({"naive pairs, 90%": emergence}, 3600.0, name("emergence"),
                         f"Fig. 6.2: emergence of dancing{suffix}")
    conditions = {}
    for r, p in REWARD_CONDITIONS:
        times = pooled_discovery_times(programmes, condition_folder(r, p))
        if times:
            conditions[f"DA_r {r:g}, DA_p {p:g}"] = times
    if conditions:
        discovery_figure(conditions, 3600.0, name("conditions"), f"Fig. 6.3: reward conditions, 80%{suffix}",
                         thesis_marks=False)
    return written
