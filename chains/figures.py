"""The figures' one style (matplotlib, headless, PNG; ``save``) and the vat's figure (Fig. 4.8).

Every figures module (pair_figures, chain_figures, emergence_figures, programme_figures) draws with this
module's ``plt`` and writes with ``save``."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

COLOURS = {"R": "tab:red", "L": "tab:green", "N": "tab:gray"}


def save(fig, path: Path, dpi: int = 110) -> None:
    """Lay the figure out, write it to ``path`` (its folder made if needed) and free it."""
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)


def vat_figure(results, network, w_max: float, minutes: float, path: Path) -> None:
    """Fig. 4.8: (a) pathway weights over time, (b) response rates per minute."""
    fig, (ax_w, ax_r) = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
    t_min = results[0].weights_t / 60.0
    pathways = {
        "w12": (network.input_node, 1), "w24": (1, network.right_node),
        "w13": (network.input_node, 2), "w35": (2, network.left_node),
    }
    styles = {"w12": ("tab:red", "-"), "w24": ("tab:red", "--"), "w13": ("tab:green", "-"), "w35": ("tab:green", "--")}
    for name, (i, j) in pathways.items():
        traj = np.stack([r.weights[:, i, j] for r in results])
        colour, ls = styles[name]
        for row in traj:
            ax_w.plot(t_min, row, color=colour, ls=ls, alpha=0.12, lw=0.8)
        ax_w.plot(t_min, traj.mean(axis=0), color=colour, ls=ls, lw=2, label=f"{name} (mean)")
    ax_w.axhline(w_max, color="k", lw=0.8, ls=":")
    ax_w.set_ylabel("weight")
    rewarded = sorted({r.rewarded for r in results})
    ax_w.set_title(f"Brain in a vat: {len(results)} run(s), rewarded {'/'.join(rewarded)}"
                   " (R pathway w12, w24; L pathway w13, w35)")
    ax_w.legend(loc="upper left", fontsize=8, ncol=2)

    edges = np.arange(0, minutes + 1e-9, 1.0)
    centres = edges[:-1] + 0.5
    for letter in ("R", "L", "N"):
        per_run = []
        for r in results:
            t = np.array([tt for tt, x in r.responses]) / 60.0
            is_x = np.array([x == letter for _, x in r.responses], dtype=float)
            total, _ = np.histogram(t, bins=edges)
            hits, _ = np.histogram(t, bins=edges, weights=is_x)
            per_run.append(np.divide(hits, total, out=np.full(len(centres), np.nan), where=total > 0))
        per_run = np.array(per_run)
        mean = np.nanmean(per_run, axis=0)
        ax_r.plot(centres, mean, marker="o", color=COLOURS[letter], label=f'rate of "{letter}"')
        if len(results) > 1:
            ax_r.fill_between(centres, np.nanpercentile(per_run, 10, axis=0), np.nanpercentile(per_run, 90, axis=0),
                              color=COLOURS[letter], alpha=0.15, lw=0)
    ax_r.set_ylim(-0.02, 1.02)
    ax_r.set_xlabel("simulated time (min)")
    ax_r.set_ylabel("response rate per minute")
    ax_r.legend(loc="center right", fontsize=8)
    save(fig, path)

