"""Brain-in-a-vat experiment (thesis §4.1.3, Figs. 4.5-4.8).

The input node is stimulated (I1 = 10) for 0.5 s, then left alone for 0.5 s,
over and over. A "Right" response under stimulus is rewarded with DA = +1,
a "Left" one punished with DA = -0.5, each delivered 3 s after the response.
All runs of an experiment step together as one batch of brains.
"""
from __future__ import annotations

import dataclasses
import statistics
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from controller.brain import Brain
from controller.agent import EVENT_LETTER
from controller.kernels import EVENT_L, EVENT_NONE, EVENT_R
from controller.params import BrainParams

from . import figures, results
from .metrics import response_rates



@dataclass(frozen=True)
class VatConfig:
    minutes: float = 10.0
    stimulus_on_s: float = 0.5
    stimulus_off_s: float = 0.5
    reward_delay_s: float = 3.0
    da_reward: float = 1.0
    da_punish: float = -0.5
    learning: bool = True
    record_every_s: float = 1.0


@dataclass
class VatRun:
    seed: int
    rewarded: str
    responses: list = field(default_factory=list)       # (t_s, letter)
    weights_t: np.ndarray | None = None                 # (samples,)
    weights: np.ndarray | None = None                   # (samples, nodes, nodes)
    t_wmax_s: float | None = None
    first_wmax_weight: str | None = None              # e.g. "w12"
    final_weights: np.ndarray | None = None


def _ticks(seconds: float, tick_s: float) -> int:
    n = round(seconds / tick_s)
    if n < 1 or abs(n * tick_s - seconds) > 1e-9:
        raise ValueError(f"{seconds} s is not a whole number of {tick_s} s control ticks")
    return n


def run_vat(seeds, rewarded, config: VatConfig = VatConfig(), params: BrainParams | None = None,
            progress=None) -> tuple[list[VatRun], Brain]:
    """Run one vat per seed; ``rewarded[i]`` is "R" or "L" for run i."""
    seeds = [int(s) for s in seeds]
    rewarded = list(rewarded)
    if len(rewarded) != len(seeds) or not set(rewarded) <= {"R", "L"}:
        raise ValueError("rewarded must give 'R' or 'L' for every seed")
    brain = Brain(seeds=seeds, params=params, learning=config.learning)
    p = brain.params
    tick_s = p.tick_s
    on, off = _ticks(config.stimulus_on_s, tick_s), _ticks(config.stimulus_off_s, tick_s)
    delay = _ticks(config.reward_delay_s, tick_s)
    n_ticks = _ticks(config.minutes * 60.0, tick_s)
    every = _ticks(config.record_every_s, tick_s)
    n_runs = len(seeds)

    reward_event = np.array([EVENT_R if r == "R" else EVENT_L for r in rewarded])
    punish_event = np.array([EVENT_L if r == "R" else EVENT_R for r in rewarded])
    pending = np.zeros((delay + 1, n_runs))       # ring buffer of future DA deliveries
    results = [VatRun(seed=s, rewarded=r) for s, r in zip(seeds, rewarded)]
    samples_t, samples_w = [], []
    reached = np.zeros(n_runs, dtype=bool)
    w_max = p.w_max
    mask = brain.network.mask

    for k in range(n_ticks):
        proximity = np.full(n_runs, (k % (on + off)) < on)
        slot = k % (delay + 1)
        da = pending[slot].copy()
        pending[slot] = 0.0
        events = brain.tick(proximity, da)
        t = (k + 1) * tick_s
        if np.any(events != EVENT_NONE):
            due = (k + delay) % (delay + 1)
            pending[due] += np.where(events == reward_event, config.da_reward, 0.0)
            pending[due] += np.where(events == punish_event, config.da_punish, 0.0)
            for i in np.flatnonzero(events):
                results[i].responses.append((round(t, 6), EVENT_LETTER[int(events[i])]))
        at_max = np.any(np.abs(brain.state.w[:, mask]) >= w_max, axis=1) & ~reached
        for i in np.flatnonzero(at_max):
            results[i].t_wmax_s = round(t, 6)
            pre, post = np.unravel_index(np.argmax(np.abs(brain.state.w[i])), mask.shape)
            results[i].first_wmax_weight = brain.network.weight_name(pre, post)
        reached |= at_max
        if (k + 1) % every == 0:
            samples_t.append(t)
            samples_w.append(brain.state.w.copy())
        if progress is not None:
            progress(1)

    t_arr = np.array(samples_t)
    w_arr = np.stack(samples_w, axis=1) if samples_w else np.zeros((n_runs, 0) + mask.shape)
    for i, res in enumerate(results):
        res.weights_t = t_arr
        res.weights = w_arr[i]
        res.final_weights = brain.state.w[i].copy()
    return results, brain


def summarise(runs: list[VatRun], brain: Brain, config: VatConfig, header: dict) -> dict:
    """The summary.json of a vat experiment: per run its rates, when a weight reached w_max, its final weights."""
    t_end = config.minutes * 60.0
    run_rows = []
    for res in runs:
        run_rows.append({
            "seed": res.seed,
            "rewarded": res.rewarded,
            "rates_last_minute": response_rates(res.responses, t_end - 60.0, t_end),
            "rates_first_minute": response_rates(res.responses, 0.0, 60.0),
            "t_wmax_s": res.t_wmax_s,
            "first_wmax_weight": res.first_wmax_weight,
            "n_responses": len(res.responses),
            "final_weights": {
                brain.network.weight_name(i, j): float(res.final_weights[i, j])
                for i, j in zip(*brain.network.edges)
            },
        })
    learned = [r for r in run_rows if r["rates_last_minute"][r["rewarded"]] == 1.0]
    t_wmax = [r["t_wmax_s"] for r in run_rows if r["t_wmax_s"] is not None]
    return {
        **header,
        "aggregate": {
            "runs": len(run_rows),
            "runs_fully_learned": len(learned),
            "runs_reaching_wmax": len(t_wmax),
            "median_t_wmax_s": statistics.median(t_wmax) if t_wmax else None,
            "mean_rewarded_rate_last_minute": statistics.fmean(
                r["rates_last_minute"][r["rewarded"]] or 0.0 for r in run_rows),
        },
        "runs": run_rows,
        "files": {"figure": "vat.png", "responses": "responses.csv", "runs": "runs.csv",
                  "final_states": "final_states.npz"},
    }


def config_of(config: VatConfig, params: BrainParams, brain: Brain, runs: int, rewarded: str) -> dict:
    """The resolved configuration a vat summary records."""
    return {"experiment": dataclasses.asdict(config), "brain": params.to_dict(), "network": brain.network.to_dict(),
            "runs": runs, "rewarded": rewarded}


def write_files(out: Path, summary: dict, runs: list[VatRun], brain: Brain, config: VatConfig) -> None:
    """summary.json, responses.csv, runs.csv, final_states.npz and vat.png (docs/files.md)."""
    run_rows = summary["runs"]
    results.write_json(out / "summary.json", summary)
    results.write_csv(out / "responses.csv", ["seed", "rewarded", "t_s", "response"],
                      ([r.seed, r.rewarded, t, x] for r in runs for t, x in r.responses))
    names = [brain.network.weight_name(i, j) for i, j in zip(*brain.network.edges)]
    results.write_csv(out / "runs.csv", ["seed", "rewarded", "R_last_min", "L_last_min", "N_last_min", "t_wmax_s", *names],
                      ([r["seed"], r["rewarded"], *(r["rates_last_minute"][x] for x in "RLN"), r["t_wmax_s"],
                        *r["final_weights"].values()] for r in run_rows))
    brain.save(out / "final_states.npz", meta={"experiment": "vat", "seeds": [r.seed for r in runs],
                                               "rewarded": [r.rewarded for r in runs]})
    figures.vat_figure(runs, brain.network, brain.params.w_max, config.minutes, out / "vat.png")
