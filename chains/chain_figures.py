"""Figures of transmission chains: each chain's rates and weight ratio by generation, and the inheritance
scatter (Figs. 5.8, 5.9, 6.5)."""
from __future__ import annotations

from pathlib import Path

from . import metrics
from .durations import label
from .figures import plt, save


def chain_figure(chains, path: Path, t_learn: float) -> None:
    """Per generation: each chain's rate of its initial direction (or of R without an expert), and w_L/w_R."""
    fig, (ax_s, ax_w) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for c in chains:
        g = [a.generation for a in c.agents]
        direction = c.initial or "R"
        ax_s.plot(g, [a.rates[direction] for a in c.agents], marker=".", alpha=0.7,
                  color={"R": "tab:red", "L": "tab:green"}.get(c.initial, "0.4"))
        ax_w.semilogy(g, [a.weight_ratio for a in c.agents], marker=".", alpha=0.7,
                      color={"R": "tab:red", "L": "tab:green"}.get(c.initial, "0.4"))
    ax_s.axhline(metrics.FAILED_BELOW, color="k", ls=":", lw=0.8)
    ax_s.set_ylabel("rate of the initial direction")
    ax_s.set_ylim(-0.02, 1.02)
    ax_s.set_title(f"{len(chains)} chain(s), t_learn {label(t_learn)}\n(red: R expert, green: L expert; "
                   "grey: no expert, the rate of R)", fontsize=10)
    ax_w.set_ylabel("w_L / w_R")
    ax_w.set_xlabel("generation")
    save(fig, path)


def inheritance_figure(chains, path: Path, t_learn: float) -> None:
    """Figs. 5.8/5.9 (and 6.5): teacher's value against its learner's, with the identity line."""
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.3))
    panels = [("success rate", lambda a: a.success, False), ("rate of L", lambda a: a.rates["L"], False),
              ("w_L / w_R", lambda a: a.weight_ratio, True)]
    for ax, (name, measure, log) in zip(axes, panels):
        pts = metrics.inheritance_points(chains, measure)
        if pts:
            x, y = zip(*pts)
            ax.scatter(x, y, s=14, alpha=0.6)
        r2 = metrics.r2_identity(pts, log=log)
        if log:
            ax.set_xscale("log")
            ax.set_yscale("log")
            lo, hi = (min(min(p) for p in pts), max(max(p) for p in pts)) if pts else (0.5, 2)
            ax.plot([lo, hi], [lo, hi], "k--", lw=0.8)
        else:
            ax.plot([0, 1], [0, 1], "k--", lw=0.8)
            ax.set_xlim(-0.03, 1.03)
            ax.set_ylim(-0.03, 1.03)
        ax.set_xlabel(f"teacher (generation N): {name}")
        ax.set_ylabel("learner (generation N+1)")
        ax.set_title(f"{name}, R2 of y = x: " + ("n/a" if r2 is None else f"{r2:.2f}"), fontsize=9)
    fig.suptitle(f"Inheritance dynamics, t_learn {label(t_learn)}, {len(chains)} chain(s)")
    save(fig, path, dpi=100)
