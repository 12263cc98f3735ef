"""Figures of the isolated-pair experiment: Fig. 4.11 (one run) and Fig. 4.13 (success vs t_learn)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .figures import COLOURS, plt, save

THESIS_SUCCESS = {5: (0.65, 0.17), 7: (0.78, 0.18), 10: (0.95, 0.10), 12: (0.99, 0.05)}  # Fig. 4.12/4.13


def run_figure(run, network, config, path: Path) -> None:
    """Fig. 4.11: (a) response scatter, (b) rolling response rates, (c) pathway weights."""
    fig, (ax_s, ax_r, ax_w) = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    ys = {"R": 2, "L": 1, "N": 0}
    for letter, y in ys.items():
        t = [tt / 60 for tt, _, x in run.responses if x == letter]
        ax_s.scatter(t, [y] * len(t), s=14, color=COLOURS[letter], label=letter)
    ax_s.set_yticks(list(ys.values()), list(ys))
    ax_s.set_title(f"learner with an {run.expert}-expert, seed {run.seed}: final success "
                   + ("n/a" if run.final_success is None else f"{run.final_success:.2f}"))
    ends = [t for t, _ in run.episode_success]
    for letter in "RLN":
        rates = []
        for t_end in ends:
            past = [x for tt, _, x in run.responses if tt <= t_end][-config.success_window:]
            rates.append(past.count(letter) / len(past) if past else np.nan)
        ax_r.plot(np.array(ends) / 60, rates, color=COLOURS[letter], marker=".", label=f'"{letter}"')
    ax_r.set_ylabel(f"rate (last {config.success_window})")
    ax_r.set_ylim(-0.02, 1.02)
    ax_r.legend(fontsize=8, loc="center right")
    w = np.array(run.episode_weights)
    names = {"w12": (0, 1), "w24": (1, network.right_node), "w13": (0, 2), "w35": (2, network.left_node)}
    styles = {"w12": ("tab:red", "-"), "w24": ("tab:red", "--"), "w13": ("tab:green", "-"), "w35": ("tab:green", "--")}
    for name, (i, j) in names.items():
        colour, ls = styles[name]
        ax_w.plot(np.array(ends) / 60, w[:, i, j], color=colour, ls=ls, label=name)
    ax_w.set_ylabel("weight")
    ax_w.set_xlabel("simulated time (min)")
    ax_w.legend(fontsize=8, ncol=4)
    save(fig, path)


def success_vs_time_figure(conditions, path: Path) -> None:
    """Fig. 4.13a: mean final success (± sd) against t_learn, with the thesis's values."""
    fig, ax = plt.subplots(figsize=(6, 4))
    measured = [c for c in conditions if c["mean_final_success"] is not None]     # None: no learner responded
    t = [c["t_learn_s"] / 60 for c in measured]
    ax.errorbar(t, [c["mean_final_success"] for c in measured], yerr=[c["std_final_success"] for c in measured],
                marker="o", capsize=3, label="this toolkit")
    if len(measured) < len(conditions):
        ax.set_title("no responses (not drawn) at t_learn " + ", ".join(
            f"{c['t_learn_s'] / 60:g} min" for c in conditions if c["mean_final_success"] is None), fontsize=9)
    tt = sorted(THESIS_SUCCESS)
    ax.errorbar(tt, [THESIS_SUCCESS[x][0] for x in tt], yerr=[THESIS_SUCCESS[x][1] for x in tt],
                marker="s", ls="--", capsize=3, color="0.4", label="thesis (Fig. 4.13)")
    ax.set_xlabel("t_learn (min)")
    ax.set_ylabel("mean final success")
    ax.set_ylim(0, 1.05)
    ax.legend()
    save(fig, path)
