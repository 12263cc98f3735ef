"""Transmission chains (thesis Chapter 5, Figs. 5.1-5.2).

Generation g pairs a teacher with a new, naive learner for t_learn; then the
teacher leaves and the learner becomes the next generation's teacher.
Learning never stops: teachers keep learning while they teach. Agent 0 is a
rule-based expert (R or L) or, without an expert, a naive learner; every
agent lives 2 * t_learn except the first and the last. A chain of N
generations is counted as the thesis counts it (§5.1: agents A0..A_{N-1}, so a
10-generation chain has 9 learners): generation g is learner A_g, g = 1..N-1.
C chains run side by side as C arenas of one simulated world, one generation at
a time.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from controller.brain import keys_from_seeds
from controller.network import dancer_network
from controller.params import BrainParams
from controller.state import NeuralState

from .metrics import response_rates
from .pair import PAIR_BRAIN, PairConfig, run_pairs, success_series
from .rig import Layout, episode_ends

DANCING = 0.9      # a generation "dances" when its learner's rate of one direction is >= 0.9
BROKEN = 0.6       # a dancing chain breaks down when a learner's rate of that direction falls below 0.6


@dataclass
class ChainAgent:
    generation: int
    rates: dict                 # R/L/N §4.2.1 rates over the last final_window_s of its learning role
    success: float | None       # rate of the chain's initial direction (None without an expert)
    weight_ratio: float         # w_L / w_R, pathway weights (docs/metrics.md)
    state: NeuralState | None = None
    n_responses: int | None = None   # the learner's responses in its learning role (None: not recorded)


@dataclass
class Chain:
    seed: int
    initial: str | None
    agents: list = field(default_factory=list)

    @property
    def emerged_generation(self):
        """First generation whose learner's rate of R or of L is >= 0.9 (None if never)."""
        for a in self.agents:
            if max(a.rates["R"] or 0.0, a.rates["L"] or 0.0) >= DANCING:
                return a.generation
        return None

    def dancing_history(self) -> list[tuple[int, str | None]]:
        """(generation, direction) each time the chain starts dancing (a learner's rate of a direction
        >= 0.9) and (generation, None) each time a dancing chain breaks down (that direction's rate
        < 0.6); a breakdown and a new start can fall in the same generation."""
        history, dancing = [], None
        for a in self.agents:
            if dancing is not None and (a.rates[dancing] or 0.0) < BROKEN:
                history.append((a.generation, None))
                dancing = None
            if dancing is None:
                for d in ("R", "L"):
                    if (a.rates[d] or 0.0) >= DANCING:
                        history.append((a.generation, d))
                        dancing = d
                        break
        return history

    @property
    def breakdowns(self) -> int:
        """Times a chain that had been dancing (a rate >= 0.9 of a direction) fell below 0.6 of that direction."""
        return sum(d is None for _, d in self.dancing_history())

    @property
    def swaps(self) -> int:
        """Behaviour swaps (thesis Fig. 6.4b): times the chain, after a breakdown, danced again in the other direction."""
        starts = [d for _, d in self.dancing_history() if d is not None]
        return sum(a != b for a, b in zip(starts, starts[1:]))


def chains_from_records(records) -> list[Chain]:
    """Chains (without neural states) from the ``chains`` list of a checkpoint or a summary.json."""
    return [Chain(seed=c["seed"], initial=c["initial"],
                  agents=[ChainAgent(a["generation"], a["rates"], a["success"], a["weight_ratio"],
                                     n_responses=a.get("n_responses")) for a in c["agents"]])
            for c in records]


def pathway_weights(w: np.ndarray, network=None) -> tuple[float, float]:
    """(w_R, w_L): product of the weights along input -> hidden -> output for each behaviour."""
    net = network or dancer_network()
    i = net.input_node
    return float(w[i, 1] * w[1, net.right_node]), float(w[i, 2] * w[2, net.left_node])


def final_rates(responses, ends, t_end: float, window: float, rolling: int = 10) -> dict:
    """Thesis §4.2.1 rates of R, L and N of (t, episode, letter) responses (docs/metrics.md, "Chains").

    After each episode end, the rate of a response type is its share of the agent's last ``rolling``
    responses (``pair.success_series``, the isolated pairs' rolling success; an episode before the
    agent's first response has none and is skipped); the final rate is the mean of those values over
    the episode ends in (t_end - window, t_end], as ``pair.finish_runs`` computes the final success.
    None when no such episode has a value.
    """
    tail = [e for e in ends if t_end - window < e <= t_end]
    out = {}
    for d in ("R", "L", "N"):
        values = [s for _, s in success_series(responses, d, tail, rolling) if s is not None]
        out[d] = float(np.mean(values)) if values else None
    return out


def tail_rates(responses, t_end: float, window: float) -> dict:
    """Raw shares of R/L/N among (t, episode, letter) responses in the last ``window`` seconds up to ``t_end``.

    Not the thesis's rates (those are ``final_rates``); kept for the pre-issue-4 emergence rule
    (``emergence.discovery(..., rule="any-agent-raw")``) and for comparison.
    """
    return response_rates([(t, x) for t, _, x in responses], t_end - window, t_end)


def generation_seed(chain_seed: int, generation: int) -> int:
    return chain_seed * 1009 + generation


def _generation(run_seeds, kinds, config, params, initial_state, rig=None, label: str = ""):
    """One generation for a batch of chains (on ``rig``, default in process): the runs' learner responses,
    and each run's new learner's (agent1's) final state."""
    runs, finals = run_pairs(run_seeds, kinds, config, params, initial_state=initial_state, rig=rig, label=label)
    layout = Layout.of(run_seeds, kinds)
    return [r.responses for r in runs], finals.state.select(layout.brain_rows(range(1, 2 * len(run_seeds), 2)))


def new_chains(seeds, initials) -> tuple[list, list]:
    """Chains before generation 1, and their agent-0 brains (None for an expert)."""
    seeds = [int(s) for s in seeds]
    initials = list(initials)
    if len(initials) != len(seeds) or not set(initials) <= {"R", "L", None}:
        raise ValueError("initials must give 'R', 'L' or None for every chain")
    network = dancer_network()
    teachers = [None if i else NeuralState.fresh(network, keys_from_seeds([generation_seed(s, 0)]))
                for s, i in zip(seeds, initials)]
    return [Chain(seed=s, initial=i) for s, i in zip(seeds, initials)], teachers


def advance_chains(chains, teachers, generation: int, config: PairConfig, params: BrainParams,
                   executor=None, chunks: int = 1, stack=None) -> None:
    """Run one generation of every chain in place (over ``executor`` in ``chunks`` if given, or over
    the bus ``stack``: chains.bus_stack)."""
    network = dancer_network()
    run_seeds = [generation_seed(c.seed, generation) for c in chains]
    kinds = [c.initial if generation == 1 and c.initial else "learner" for c in chains]
    newcomers = [NeuralState.fresh(network, keys_from_seeds([rs])) for rs in run_seeds]

    def job(idx):
        rows = [st for i in idx for st in (teachers[i], newcomers[i]) if st is not None]
        return ([run_seeds[i] for i in idx], [kinds[i] for i in idx], config, params, NeuralState.stack(rows))

    ends = episode_ends(config)
    parts = np.array_split(np.arange(len(chains)), max(1, min(chunks, len(chains))))
    if stack is not None:
        parts = [np.arange(len(chains))]
        outputs = [_generation(*job(parts[0]), rig=stack.rig(), label=f"before generation {generation}")]
    elif executor is None:
        outputs = [_generation(*job(idx)) for idx in parts]
    else:
        outputs = [f.result() for f in [executor.submit(_generation, *job(idx)) for idx in parts]]
    for idx, (responses, learners) in zip(parts, outputs):
        for j, i in enumerate(idx):
            chain, learner = chains[i], learners.select(j)
            rates = final_rates(responses[j], ends, config.t_learn_s, config.final_window_s, config.success_window)
            w_r, w_l = pathway_weights(learner.w[0], network)
            chain.agents.append(ChainAgent(generation=generation, rates=rates,
                                           success=rates[chain.initial] if chain.initial else None,
                                           weight_ratio=w_l / w_r, state=learner, n_responses=len(responses[j])))
            teachers[i] = learner


def run_chains(seeds, initials, generations: int, config: PairConfig = PairConfig(),
               brain_params: BrainParams | None = None, progress=None) -> list[Chain]:
    """``initials[i]`` is "R"/"L" (agent 0 an expert) or None (agent 0 a naive learner).

    ``generations`` is the thesis's N (§5.1: agents A0..A_{N-1}): N - 1 learners, generations 1..N-1.
    """
    if generations < 2:
        raise ValueError("a chain needs at least 2 generations (A0 and one learner)")
    params = PAIR_BRAIN if brain_params is None else brain_params
    chains, teachers = new_chains(seeds, initials)
    for g in range(1, generations):
        advance_chains(chains, teachers, g, config, params)
        if progress is not None:
            progress(round(config.t_learn_s / 0.1) * len(chains))
    return chains
