"""Figures of emergence: the share of pairs that discovered dancing over time (Fig. 6.2's curve, `run emergence`)
and Fig. 6.1 (`diagnose emergence`)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .figures import plt, save


def emergence_figure(times, n_pairs: int, directions: dict, t_learn_s: float, path: Path) -> None:
    """The share of pairs that discovered dancing by each time (Fig. 6.2's curve)."""
    fig, ax = plt.subplots(figsize=(6, 4))
    grid = np.linspace(0, t_learn_s, 200)
    ax.plot(grid / 60, [sum(t <= g for t in times) / n_pairs for g in grid], lw=2)
    ax.set_xlabel("simulated time (min)")
    ax.set_ylabel("share of pairs that discovered dancing")
    ax.set_ylim(0, 1.02)
    ax.set_title(f"{n_pairs} naive pairs; R {directions['R']}, L {directions['L']}")
    save(fig, path)


def draw_fig6_1(path: Path, runs, pairs, ends) -> None:
    """Fig. 6.1: (a, b) agent0's R and L rates over 20-episode windows, (c, d) its pathway weights w_R, w_L."""
    from .diagnose import pathway_series, window_rates

    fig, axes = plt.subplots(2, max(1, len(runs)), figsize=(6 * max(1, len(runs)), 6), squeeze=False)
    minutes = np.array(ends) / 60
    for col, (run, pair) in enumerate(zip(runs, pairs)):
        rates = window_rates(run.agent0_responses, len(ends))
        top, bottom = axes[0, col], axes[1, col]
        top.plot(minutes, rates[:, 0], color="tab:red", label="Right")
        top.plot(minutes, rates[:, 1], color="tab:blue", label="Left")
        top.set_ylim(0, 1.02)
        top.set_ylabel("response rate (20 episodes)")
        found = "never" if pair.discovered_s is None else f"{pair.discovered_s / 60:.1f} min"
        top.set_title(f"({'ab'[col % 2]}) pair seed {run.seed}: discovered {found}")
        paths = pathway_series(run.agent0_episode_weights)
        bottom.plot(np.concatenate([[0], minutes]), paths[:, 0], color="tab:red", label="w_R")
        bottom.plot(np.concatenate([[0], minutes]), paths[:, 1], color="tab:blue", label="w_L")
        bottom.set_ylabel("pathway weight (product)")
        bottom.set_xlabel("simulated time (min)")
        bottom.set_title(f"({'cd'[col % 2]}) agent0's w_R = w12·w24, w_L = w13·w35")
        for ax in (top, bottom):
            if pair.discovered_s is not None:
                ax.axvline(pair.discovered_s / 60, color="grey", ls="--", lw=1)
            ax.legend(loc="upper left")
    save(fig, path)
