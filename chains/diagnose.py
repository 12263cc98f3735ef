"""The mechanism of emergence (thesis §6.1.2, Fig. 6.1), measured on the logs of naive pairs.

"Since agent responses are initially random, the weights of the pathways leading to either R or L
response change in a 'random walk' while keeping a weight ratio close to 1. When noise makes both
agents turn in the same direction, all connections are strengthened; when they turn in opposite
directions and crash, they are weakened." Every function here is pure, over one pair's logs
(``chains.pair.PairRun``: outcomes, meetings, responses, weights at each episode end); definitions in
docs/metrics.md, "Emergence diagnostics".
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from controller.network import Network, dancer_network

from .emergence import DEFAULT_RATES, discovery

KINDS = ("dance", "crash", "meeting", "none")   # an episode's kind, the first that applies
RATIO_BAND = (0.8, 1.25)                        # "a weight ratio close to 1"
FIG61_WINDOW = 20                               # Fig. 6.1: "a rolling window of 20 episodes of interaction"


def episode_kinds(outcomes, meetings, n_episodes: int) -> list[str]:
    """Per episode: "dance" if the observer judged a dance in it, else "crash" if a crash, else "meeting"
    if the robots came within the observer's meeting distance, else "none" (no meeting at all)."""
    judged = {}
    for _, episode, kind, _ in outcomes:
        judged.setdefault(episode, set()).add("crash" if kind == "stall" else kind)
    met = {episode for episode, _ in meetings}
    out = []
    for e in range(n_episodes):
        kinds = judged.get(e, set())
        out.append("dance" if "dance" in kinds else "crash" if "crash" in kinds else
                   "meeting" if e in met else "none")
    return out


def pathway_series(weights, network: Network | None = None) -> np.ndarray:
    """(episodes + 1, 2): w_R and w_L (products along input -> hidden -> output, chains.chain.pathway_weights)
    at the start (initial weights) and at each episode end."""
    net = network or dancer_network()
    w = np.concatenate([net.initial_weights[None], np.asarray(weights, dtype=float).reshape(-1, *net.initial_weights.shape)])
    i = net.input_node
    return np.stack([w[:, i, 1] * w[:, 1, net.right_node], w[:, i, 2] * w[:, 2, net.left_node]], axis=1)


def weight_deltas(weights, network: Network | None = None) -> np.ndarray:
    """(episodes, nodes, nodes): each episode's change of every weight (the first from the initial weights)."""
    net = network or dancer_network()
    w = np.concatenate([net.initial_weights[None], np.asarray(weights, dtype=float).reshape(-1, *net.initial_weights.shape)])
    return np.diff(w, axis=0)


def first_responses(responses, n_episodes: int) -> list:
    """Per episode: the agent's first R or L response in it, or None (no response, or only nulls)."""
    first = [None] * n_episodes
    for _, episode, letter in responses:
        if 0 <= episode < n_episodes and first[episode] is None and letter in "RL":
            first[episode] = letter
    return first


def chosen_pathway_deltas(pathways: np.ndarray, first) -> list:
    """Per episode with a response: (Δ of the pathway the agent chose first, Δ of the other), from the (episodes
    + 1, 2) w_R, w_L series; None where the agent chose nothing."""
    delta = np.diff(pathways, axis=0)
    out = []
    for d, letter in zip(delta, first):
        chosen = {"R": 0, "L": 1}.get(letter)
        out.append(None if chosen is None else (float(d[chosen]), float(d[1 - chosen])))
    return out


def first_meeting_delays(meetings, t_reset_s: float) -> list[float]:
    """Seconds from each episode's reset to the robots' first meeting in it (episodes with a meeting)."""
    return [round(t - episode * t_reset_s, 6) for episode, t in meetings]


def ratio_band_share(pathways: np.ndarray, band=RATIO_BAND) -> float | None:
    """Share of the rows of (w_R, w_L) whose ratio w_L / w_R lies within ``band`` (None for no rows)."""
    if len(pathways) == 0:
        return None
    ratio = pathways[:, 1] / pathways[:, 0]
    return float(np.mean((ratio >= band[0]) & (ratio <= band[1])))


def window_rates(responses, n_episodes: int, window: int = FIG61_WINDOW) -> np.ndarray:
    """Fig. 6.1a/b: after each episode e, the shares of R and of L among the agent's responses in
    episodes e - window + 1 .. e. (n_episodes, 2); 0 where there was no response."""
    counts = np.zeros((n_episodes, 3))
    for _, episode, letter in responses:
        if 0 <= episode < n_episodes:
            counts[episode, "RLN".index(letter)] += 1
    cumulative = np.concatenate([np.zeros((1, 3)), np.cumsum(counts, axis=0)])
    lo = np.maximum(np.arange(n_episodes) + 1 - window, 0)
    inside = cumulative[1:] - cumulative[lo]
    total = inside.sum(axis=1, keepdims=True)
    return np.divide(inside[:, :2], total, out=np.zeros((n_episodes, 2)), where=total > 0)


@dataclass
class PairMechanism:
    """One pair's measurements before its discovery (all episodes when it never discovered)."""
    seed: int
    discovered_s: float | None
    discovered_80_s: float | None
    episodes: int                  # episodes before discovery
    kinds: dict                    # episode kind -> count, before discovery
    dance_deltas: list             # per agent with a brain: (dance episodes, nodes, nodes) weight changes
    crash_deltas: list
    pathway_deltas: dict           # kind -> list of Δ(w_R + w_L), both agents pooled
    chosen_deltas: dict            # kind -> list of (Δ chosen pathway, Δ other pathway), both agents pooled
    band_share: float | None       # share of pre-discovery episode ends with w_L / w_R in RATIO_BAND, both agents
    meeting_delays: list           # s from reset to first meeting, episodes before discovery

    @property
    def lag_80_90_s(self) -> float | None:
        if self.discovered_s is None or self.discovered_80_s is None:
            return None
        return self.discovered_s - self.discovered_80_s


def agent_logs(run) -> list:
    """(weights at each episode end, responses) of every agent of the pair with a brain (agent0, agent1)."""
    return [(w, r) for w, r in ((run.agent0_episode_weights, run.agent0_responses), (run.episode_weights, run.responses))
            if len(w)]


def pair_mechanism(run, episode_ends, t_reset_s: float, threshold: float = 0.9, network: Network | None = None,
                   rates: str = DEFAULT_RATES) -> PairMechanism:
    """The mechanism measurements of one naive pair; "before discovery" means the episodes ending at or before
    the pair's discovery at ``threshold`` (chains.emergence.discovery, the pair rule, its rates over ``rates``)."""
    ends = list(episode_ends)
    t_found, _ = discovery(run, ends, threshold, rates=rates)
    t_80, _ = discovery(run, ends, 0.8, rates=rates)
    n_before = len(ends) if t_found is None else sum(t <= t_found + 1e-9 for t in ends)
    kinds = episode_kinds(run.outcomes, run.meetings, len(ends))[:n_before]
    dance, crash, band_rows = [], [], []
    by_kind = {k: [] for k in KINDS}
    chosen = {k: [] for k in KINDS}
    for log, responses in agent_logs(run):
        deltas = weight_deltas(log[:n_before], network)
        paths = pathway_series(log[:n_before], network)
        path_delta = np.diff(paths.sum(axis=1))
        dance.append(deltas[[k == "dance" for k in kinds]])
        crash.append(deltas[[k == "crash" for k in kinds]])
        for k, d in zip(kinds, path_delta):
            by_kind[k].append(float(d))
        for k, pair in zip(kinds, chosen_pathway_deltas(paths, first_responses(responses, n_before))):
            if pair is not None:
                chosen[k].append(pair)
        band_rows.append(paths[1:])
    band = ratio_band_share(np.concatenate(band_rows)) if band_rows else None
    delays = [d for (e, _), d in zip(run.meetings, first_meeting_delays(run.meetings, t_reset_s)) if e < n_before]
    return PairMechanism(run.seed, t_found, t_80, n_before, {k: kinds.count(k) for k in KINDS}, dance, crash,
                         by_kind, chosen, band, delays)


def _mean(values):
    values = list(values)
    return float(np.mean(values)) if values else None


def summarise_mechanism(pairs: list[PairMechanism], network: Network | None = None) -> dict:
    """Pooled over pairs and agents: mean Δw of every connection per dance and per crash episode, mean Δ of the
    pathway total w_R + w_L per episode kind, shares of episode kinds, delay to the first meeting, ratio band,
    80 % -> 90 % lag; and the mechanism acceptance of issue 13."""
    net = network or dancer_network()
    pre, post = net.edges
    names = [net.weight_name(int(i), int(j)) for i, j in zip(pre, post)]
    connections = {}
    for kind, attr in (("dance", "dance_deltas"), ("crash", "crash_deltas")):
        stacked = [d for p in pairs for d in getattr(p, attr) if len(d)]
        all_d = np.concatenate(stacked) if stacked else np.zeros((0, net.n_nodes, net.n_nodes))
        connections[kind] = {n: (float(all_d[:, i, j].mean()) if len(all_d) else None)
                             for n, i, j in zip(names, pre, post)}
        connections[kind]["episodes"] = int(len(all_d))
    pathway = {k: _mean(d for p in pairs for d in p.pathway_deltas[k]) for k in KINDS}
    chosen = {}
    for k in ("dance", "crash"):
        rows = [c for p in pairs for c in p.chosen_deltas[k]]
        chosen[k] = {"chosen": _mean(c for c, _ in rows), "other": _mean(o for _, o in rows), "episodes": len(rows)}
    kinds = {k: sum(p.kinds[k] for p in pairs) for k in KINDS}
    n_episodes = sum(kinds.values())
    delays = [d for p in pairs for d in p.meeting_delays]
    bands = [p.band_share for p in pairs if p.band_share is not None]
    band_all = (sum(p.band_share * p.episodes for p in pairs if p.band_share is not None)
                / max(1, sum(p.episodes for p in pairs if p.band_share is not None))) if bands else None
    lags = [p.lag_80_90_s for p in pairs if p.lag_80_90_s is not None]
    gain, loss = pathway["dance"], pathway["crash"]
    checks = {
        "dance raises the pathways": gain is not None and gain > 0,
        "crash lowers the pathways": loss is not None and loss < 0,
        "crash decrease >= 1/3 of dance increase": (gain is not None and loss is not None and gain > 0
                                                    and -loss >= gain / 3),
        "ratio within [0.8, 1.25] most of the time": band_all is not None and band_all > 0.5,
    }
    return {
        "pairs": len(pairs),
        "pre_discovery_episodes": n_episodes,
        "episode_kinds": kinds,
        "episode_shares": {k: (v / n_episodes if n_episodes else None) for k, v in kinds.items()},
        "no_meeting_share": kinds["none"] / n_episodes if n_episodes else None,
        "connection_delta_per_episode": connections,
        "pathway_total_delta_per_episode": pathway,
        "crash_to_dance_ratio": (-loss / gain) if gain and loss is not None else None,
        "chosen_pathway_delta_per_episode": chosen,
        "first_meeting_s": {"mean": _mean(delays), "median": float(np.median(delays)) if delays else None,
                            "episodes": len(delays)},
        "ratio_band": {"band": list(RATIO_BAND), "share_of_time": band_all,
                       "pairs_mostly_in_band": sum(b > 0.5 for b in bands), "pairs": len(bands)},
        "lag_80_90_s": {"mean": _mean(lags), "median": float(np.median(lags)) if lags else None,
                        "max": max(lags) if lags else None, "pairs": len(lags)},
        "mechanism": {"checks": checks, "holds": all(checks.values())},
    }


def example_pairs(pairs: list[PairMechanism], targets_s=(15 * 60.0, 40 * 60.0)) -> list[int]:
    """Indices of the pairs whose discovery is nearest to each target time (Fig. 6.1: about 15 and 40 min),
    distinct where possible; pairs that never discovered are chosen last."""
    chosen = []
    for target in targets_s:
        order = sorted(range(len(pairs)), key=lambda k: (k in chosen, abs((pairs[k].discovered_s or math.inf) - target)))
        if order:
            chosen.append(order[0])
    return chosen
