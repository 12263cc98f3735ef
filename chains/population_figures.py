"""Figures of a population run: preference shares over time, the arena map, an animation."""
from __future__ import annotations

from collections import defaultdict

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.animation import FuncAnimation, PillowWriter  # noqa: E402

COLOUR = {"R": "tab:red", "L": "tab:blue", "N": "tab:gray", None: "white"}
MAX_FRAMES = 240


def shares_figure(pop, path) -> None:
    fig, ax = plt.subplots(figsize=(7, 3.2))
    t = [s["t_s"] / 60 for s in pop.samples]
    for d in "RLN":
        ax.plot(t, [s[f"share_{d}"] if s[f"share_{d}"] is not None else float("nan") for s in pop.samples],
                color=COLOUR[d], label=d)
    ax.axhline(0.9, color="k", lw=0.6, ls=":")
    ax.set(xlabel="time (min)", ylabel="share of adults", ylim=(-0.02, 1.02),
           title=f"{pop.config.n_agents} agents, spawn {pop.config.spawn}, seed {pop.seed}")
    ax.legend(loc="upper left", frameon=False, ncol=3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _frames(pop):
    by_t = defaultdict(list)
    for row in pop.snapshots:
        by_t[row[0]].append(row)
    times = sorted(by_t)
    step = max(1, len(times) // MAX_FRAMES)
    return [(t, by_t[t]) for t in times[::step]]


def _draw(ax, pop, t, rows) -> None:
    w, h = pop.config.arena
    ax.clear()
    ax.set(xlim=(0, w), ylim=(0, h), aspect="equal", xticks=[], yticks=[], title=f"t = {t / 60:.1f} min")
    for _, _, _, x, y, _, _, pref, adult in rows:
        ax.scatter(x, y, s=60, color=COLOUR[pref], edgecolors="k", linewidths=0.5 if adult else 1.5,
                   alpha=1.0 if adult else 0.5)


def map_figure(pop, path) -> None:
    frames = _frames(pop)
    fig, ax = plt.subplots(figsize=(4.5, 4.5))
    if frames:
        _draw(ax, pop, *frames[-1])
    ax.text(0.01, -0.06, "red R, blue L, grey N, white none; faint: not an adult learner", transform=ax.transAxes, fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def animation(pop, path) -> None:
    frames = _frames(pop)
    if not frames:
        return
    fig, ax = plt.subplots(figsize=(4, 4))
    anim = FuncAnimation(fig, lambda i: _draw(ax, pop, *frames[i]), frames=len(frames))
    anim.save(path, writer=PillowWriter(fps=8))
    plt.close(fig)
