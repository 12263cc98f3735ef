"""Rendering a recorded episode: an animated GIF and a PNG strip of frames.

Shows the two robots (circles with a heading mark, coloured by behaviour:
grey = random walk, red = dancing R, green = dancing L), their IR rays
(length = the distance the reading stands for, up to the 7 cm range), trails,
and the observer's verdict when it is given.
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.animation import FuncAnimation, PillowWriter  # noqa: E402

from controller.epuck import BODY_RADIUS_M, IR_HEADINGS_RAD, IR_POSITIONS_M  # noqa: E402
from sim_backend import ir  # noqa: E402

BEHAVIOUR_COLOURS = {0: "0.55", 1: "tab:red", 2: "tab:green"}
VERDICT = {1: "dance", 2: "crash"}


def _frame_artist(ax, rec, i, radius, labels):
    ax.clear()
    poses = np.array(rec.poses)
    lo = poses[:, :, :2].reshape(-1, 2).min(axis=0) - 0.08
    hi = poses[:, :, :2].reshape(-1, 2).max(axis=0) + 0.08
    span = max(hi - lo)
    centre = (lo + hi) / 2
    ax.set_xlim(centre[0] - span / 2, centre[0] + span / 2)
    ax.set_ylim(centre[1] - span / 2, centre[1] + span / 2)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    for r in range(2):
        ax.plot(poses[: i + 1, r, 0], poses[: i + 1, r, 1], color=("tab:blue", "tab:orange")[r], lw=0.8, alpha=0.6)
        x, y, h = poses[i, r]
        colour = BEHAVIOUR_COLOURS.get(int(rec.behaviour[i][r]), "k")
        ax.add_patch(plt.Circle((x, y), radius, fc=colour, ec="k", alpha=0.8))
        ax.plot([x, x + radius * np.cos(h)], [y, y + radius * np.sin(h)], "k-", lw=1.5)
        dist = np.minimum(ir.distance_for_raw(np.asarray(rec.ir[i][r], dtype=float)), ir.MAX_RANGE_M)
        dist = np.where(np.asarray(rec.ir[i][r]) > 1.2 * ir.LOOKUP_VALUE[-1], dist, ir.MAX_RANGE_M)
        for s in range(8):
            c, sn = np.cos(h), np.sin(h)
            ox = x + c * IR_POSITIONS_M[s, 0] - sn * IR_POSITIONS_M[s, 1]
            oy = y + sn * IR_POSITIONS_M[s, 0] + c * IR_POSITIONS_M[s, 1]
            a = h + IR_HEADINGS_RAD[s]
            hit = rec.ir[i][r][s] > 1.2 * ir.LOOKUP_VALUE[-1]       # clearly above the no-object floor
            ax.plot([ox, ox + dist[s] * np.cos(a)], [oy, oy + dist[s] * np.sin(a)],
                    color="tab:purple" if hit else "0.8", lw=1.0 if hit else 0.5)
        ax.text(x, y + radius * 1.4, labels[r], ha="center", fontsize=7)
    verdicts = [VERDICT[o] for o in rec.outcome[: i + 1] if o in VERDICT]
    ax.set_title(f"run {rec.run} episode {rec.episode}  t = {rec.t[i]:.1f} s"
                 + (f"  [{verdicts[-1]}]" if verdicts else ""), fontsize=8)


def render_gif(rec, path: Path, radius: float = BODY_RADIUS_M, labels=("expert", "learner"), every: int = 1) -> None:
    fig, ax = plt.subplots(figsize=(4, 4), dpi=80)
    frames = range(0, len(rec.t), every)
    anim = FuncAnimation(fig, lambda i: _frame_artist(ax, rec, i, radius, labels), frames=frames)
    path.parent.mkdir(parents=True, exist_ok=True)
    anim.save(path, writer=PillowWriter(fps=10))
    plt.close(fig)


def render_strip(rec, path: Path, radius: float = BODY_RADIUS_M, labels=("expert", "learner"), n_frames: int = 6) -> None:
    fig, axes = plt.subplots(1, n_frames, figsize=(2.6 * n_frames, 2.8), dpi=90)
    for ax, i in zip(axes, np.linspace(0, len(rec.t) - 1, n_frames).astype(int)):
        _frame_artist(ax, rec, i, radius, labels)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
