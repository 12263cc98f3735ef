"""Measures of a population's spatial culture (docs/metrics.md, "Populations")."""
from __future__ import annotations

import math

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial.distance import pdist, squareform


def domains(xy, preferences, adults, radius_m: float) -> dict:
    """Domains: connected groups of adult agents sharing a preferred direction (R or L), two agents
    being connected when closer than ``radius_m``; the border: the share of neighbouring adult pairs
    (closer than ``radius_m``, both with a direction) whose directions differ."""
    idx = [i for i in adults if preferences[i] in ("R", "L")]
    out = {"domains_R": 0, "domains_L": 0, "largest_domain": 0, "border_share": None}
    if not idx:
        return out
    near = squareform(pdist(np.asarray(xy, dtype=float)[idx])) < radius_m
    prefs = np.array([preferences[i] for i in idx])
    same = near & (prefs[:, None] == prefs[None, :])
    _, labels = connected_components(csr_matrix(same), directed=False)
    for label in np.unique(labels):
        members = labels == label
        out[f"domains_{prefs[members][0]}"] += 1
        out["largest_domain"] = max(out["largest_domain"], int(members.sum()))
    upper = np.triu(near, 1)
    if upper.any():
        out["border_share"] = float((upper & (prefs[:, None] != prefs[None, :])).sum() / upper.sum())
    return out


def consensus_time(samples, threshold: float = 0.9, min_adults: int = 2):
    """The first sample time at which at least ``threshold`` of the adults (at least ``min_adults`` of
    them) share R or L, and which."""
    for s in samples:
        if s["adults"] >= min_adults:
            for d in "RL":
                if s[f"share_{d}"] is not None and s[f"share_{d}"] >= threshold:
                    return s["t_s"], d
    return None, None


def population_consensus(pop, threshold: float = 0.9):
    """consensus_time of a population run: among at least a quarter of its agents (and at least 2) as adults."""
    return consensus_time(pop.samples, threshold, max(2, math.ceil(pop.config.n_agents / 4)))


def inheritance(records, rolling: int) -> dict:
    """Of the agents that died with a preferred direction and were born into a majority, the share
    whose direction is that majority's."""
    pairs = [(r.preference(rolling), r.majority_at_birth) for r in records
             if r.died_s is not None and r.majority_at_birth in ("R", "L")]
    pairs = [(p, m) for p, m in pairs if p in ("R", "L")]
    return {"n": len(pairs), "share_as_majority": (sum(p == m for p, m in pairs) / len(pairs)) if pairs else None}
