"""One batch of pairs (one learning time) in this process, over an executor, over the bus or in the lab."""
from __future__ import annotations

import numpy as np

from .pair import run_pairs


def _chunk_job(seeds, experts, config, params, record):
    runs, finals = run_pairs(seeds, experts, config, params, record=record)
    return runs, finals.state, finals.recordings


def run_condition(seeds, experts, config, params, pool, chunks: int, progress, record,
                  bus: bool = False, lab: str | None = None, clock_scale: float = 1.0,
                  clients=None) -> tuple[list, object, list]:
    """All runs of one t_learn, in this process or split over an executor (same numbers either way).

    ``bus``: every component runs as a separate process over Zenoh (chains.bus_stack); no renderings.
    ``clients``: over a secured router, the folder of the users' client configs.
    """
    if bus or lab:
        from .bus_pairs import bus_stack
        with bus_stack(True, len(seeds), config, lab, clock_scale, clients) as stack:
            runs, finals = run_pairs(seeds, experts, config, params, progress=progress, rig=stack.rig())
        return runs, finals.state, []
    if pool is None or len(seeds) < 2:
        runs, finals = run_pairs(seeds, experts, config, params, progress=progress, record=record)
        return runs, finals.state, finals.recordings
    parts = np.array_split(np.arange(len(seeds)), min(chunks, len(seeds)))
    futures = [pool.submit(_chunk_job, [seeds[i] for i in c], [experts[i] for i in c], config, params,
                           [(r - c[0], e) for r, e in record if c[0] <= r <= c[-1]]) for c in parts]
    out_runs, states, recordings = [], [], []
    for c, fut in zip(parts, futures):
        runs, state, recs = fut.result()
        out_runs += runs
        states.append(state)
        for rec in recs:
            rec.run += int(c[0])
        recordings += recs
        progress(round(config.t_learn_s / 0.1) * len(c) / len(seeds))
    from controller.state import NeuralState
    return out_runs, NeuralState.stack(states), recordings
